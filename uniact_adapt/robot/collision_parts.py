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

import re
import struct
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from uniact_adapt.config import write_text_atomic
from uniact_adapt.robot.urdf import parse_urdf_xml, quiet_c_output

with quiet_c_output():
    import pybullet as p  # prints its build time on first import

PARTS_SUFFIX = "_convex_parts.obj"
# V-HACD's voxel count: the SO-101's wrist and jaw split in 1-2 s into 5-7 parts.
VOXELS = 100_000


def read_triangles(path: Path) -> np.ndarray | None:
    """(N, 3, 3) triangles of an STL (binary or ASCII) or OBJ file; None for other formats."""
    suffix = path.suffix.lower()
    if suffix == ".stl":
        data = path.read_bytes()
        if data[:5] == b"solid" and b"facet" in data[:512]:
            numbers = re.findall(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", data)
            return np.array(numbers, dtype=float).reshape(-1, 3, 3)
        count = struct.unpack("<I", data[80:84])[0]
        record = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])
        return np.frombuffer(data[84:84 + record.itemsize * count], dtype=record)["vertices"].astype(float)
    if suffix == ".obj":
        vertices, triangles = [], []
        for line in path.read_text(errors="replace").splitlines():
            words = line.split()
            if words[:1] == ["v"]:
                vertices.append([float(v) for v in words[1:4]])
            elif words[:1] == ["f"]:
                corners = [int(word.split("/")[0]) for word in words[1:]]
                corners = [c - 1 if c > 0 else len(vertices) + c for c in corners]  # 1-based, or negative from the end
                triangles += [(corners[0], corners[k], corners[k + 1]) for k in range(1, len(corners) - 1)]
        return np.asarray(vertices, dtype=float)[np.asarray(triangles, dtype=int)] if triangles else None
    return None


def _write_obj(triangles: np.ndarray, path: Path) -> None:
    vertices, index = np.unique(triangles.reshape(-1, 3), axis=0, return_inverse=True)
    faces = index.reshape(-1, 3) + 1
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices] + [f"f {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def convex_parts(mesh: Path) -> Path | None:
    """Write `mesh`'s V-HACD decomposition beside it and return its path; None when the mesh's
    format cannot be read here (COLLADA) or it has no triangles."""
    triangles = read_triangles(mesh)
    if triangles is None or len(triangles) == 0:
        return None
    out = mesh.with_name(mesh.stem + PARTS_SUFFIX)
    with tempfile.TemporaryDirectory() as folder:
        source = Path(folder) / "mesh.obj"
        _write_obj(triangles, source)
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
    robot = parse_urdf_xml(Path(urdf_path))
    wanted = set(gripper_links(robot, gripper_joints))
    split: dict[str, Path | None] = {}  # a mesh several links share is split once
    for link in robot.findall("link"):
        if link.get("name") not in wanted:
            continue
        for mesh in link.findall("collision/geometry/mesh"):
            name = mesh.get("filename", "")
            if "://" in name or Path(name).is_absolute() or name.endswith(PARTS_SUFFIX):
                continue  # a copy's meshes are relative to it (urdf_import)
            if name not in split:
                split[name] = convex_parts(Path(urdf_path).parent / name)
            if split[name] is not None:
                mesh.set("filename", Path(name).with_name(split[name].name).as_posix())
    done = [name for name, parts in split.items() if parts is not None]
    if done:
        write_text_atomic(Path(urdf_path), '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n")
    return done
