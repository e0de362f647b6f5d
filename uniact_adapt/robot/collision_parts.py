"""Gripper collision meshes split into convex parts, so that PyBullet can simulate a grasp.

PyBullet collides a link's mesh as its convex hull. Where a fixed jaw is cut in one piece with
the wrist (the SO-101's `gripper_link`), that hull is a solid wedge that fills the gap between
the jaws, and a cube the moving jaw closes on is pressed against a slope and squeezed out.
`split_gripper_collisions` runs PyBullet's V-HACD on the collision meshes (STL or OBJ) of the
gripper's links, each finger joint's link and the link it hangs from, in a URDF copy: it writes
`<mesh>_convex_parts.obj` beside each mesh and points the `<collision>` at it, which PyBullet
loads as one convex hull per part. Visual meshes are kept, and Pinocchio reads no collisions.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from uniact_adapt.config import write_text_atomic
from uniact_adapt.robot.mesh_files import read_triangles, write_obj
from uniact_adapt.robot.urdf import quiet_c_output
from uniact_adapt.robot.urdf_import import point_meshes_at_derived

with quiet_c_output():
    import pybullet as p  # prints its build time on first import

PARTS_SUFFIX = "_convex_parts.obj"
# V-HACD's voxel count: the SO-101's wrist and jaw split in 1-2 s into 5-7 parts.
VOXELS = 100_000


def convex_parts(mesh: Path) -> Path | None:
    """Write `mesh`'s V-HACD decomposition beside it and return its path; None when the mesh's
    format cannot be read here or it has no triangles."""
    triangles = read_triangles(mesh)
    if triangles is None or len(triangles) == 0:
        return None
    out = mesh.with_name(mesh.stem + PARTS_SUFFIX)
    with tempfile.TemporaryDirectory() as folder:
        source = Path(folder) / "mesh.obj"
        write_obj(triangles, source)
        staged = Path(folder) / "parts.obj"
        with quiet_c_output():  # V-HACD prints its progress to stdout
            p.vhacd(str(source), str(staged), str(Path(folder) / "vhacd.log"), resolution=VOXELS)
        write_text_atomic(out, staged.read_text())
    return out


def gripper_links(robot: ET.Element, gripper_joints: list[str]) -> list[str]:
    """Each finger joint's child link and the link it hangs from, which may carry a fixed jaw."""
    links = []
    for joint in robot.findall("joint"):  # not a <transmission>'s joints
        if joint.get("name") in gripper_joints:
            for end in ("parent", "child"):
                link = joint.find(end).get("link")
                if link not in links:
                    links.append(link)
    return links


def split_gripper_collisions(urdf_path: Path, gripper_joints: list[str]) -> list[str]:
    """Point the gripper links' collision meshes of the URDF at (`urdf_path`, rewritten in place)
    at their convex parts; returns the meshes split, as the URDF names them."""

    def gripper_collision_meshes(robot: ET.Element) -> list[ET.Element]:
        wanted = set(gripper_links(robot, gripper_joints))
        return [mesh for link in robot.findall("link") if link.get("name") in wanted for mesh in link.findall("collision/geometry/mesh")]

    return point_meshes_at_derived(urdf_path, gripper_collision_meshes, convex_parts, PARTS_SUFFIX)
