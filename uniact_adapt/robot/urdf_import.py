"""Copying a URDF and every file it references into a workspace, so that the workspace alone
defines the robot (a later edit or move of the user's files changes nothing).

The copy is `<folder>/<name>.urdf` with the files under `<folder>/meshes/`, laid out as they lay
below their deepest common folder: a mesh's own relative references (an OBJ's material library,
a COLLADA file's textures) still hold, and the URDF's filenames are rewritten to relative paths.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable
from pathlib import Path
from urllib.parse import unquote

from uniact_adapt.robot.urdf import parse_urdf_xml, urdf_file_references, write_urdf_xml

MESH_FOLDER = "meshes"
# .mtl statements whose last word is a texture file.
_MTL_TEXTURE_KEYS = ("map_ka", "map_kd", "map_ks", "map_ns", "map_d", "map_bump", "bump", "disp", "decal", "refl")


def copy_urdf_with_files(source: Path, destination: Path) -> None:
    """Write the URDF at `source` to `destination`, and the files it references below
    `destination`'s folder. A referenced file that cannot be found is refused before any write."""
    source = Path(source)
    root = parse_urdf_xml(source)
    references = urdf_file_references(root, source)
    files = _with_companions(sorted({reference.path for reference in references}))
    if files:
        common = Path(os.path.commonpath([file.parent for file in files]))
        copied = {file: Path(MESH_FOLDER) / file.relative_to(common) for file in files}
        for file, relative in copied.items():
            target = destination.parent / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(file, target)
        for reference in references:
            reference.element.set("filename", copied[reference.path].as_posix())
    write_urdf_xml(destination, root)


def _with_companions(meshes: list[Path]) -> list[Path]:
    """The meshes and the files they load in turn, where present. A missing companion is left out:
    PyBullet and Pinocchio load the mesh without its material or texture, and so does the copy."""
    found = list(meshes)
    for file in found:  # grows while it is walked: an OBJ names an MTL, which names textures
        for name in _companion_names(file):
            companion = (file.parent / name).resolve()
            # Absolute names are skipped: the mesh file would still point at the original.
            if not Path(name).is_absolute() and companion.is_file() and companion not in found:
                found.append(companion)
    return found


def _companion_names(file: Path) -> list[str]:
    suffix = file.suffix.lower()
    if suffix not in (".obj", ".mtl", ".dae"):
        return []
    text = file.read_text(errors="replace")
    if suffix == ".dae":
        return [unquote(name.removeprefix("file://")) for name in re.findall(r"<init_from>\s*([^<]+?)\s*</init_from>", text)]
    names = []
    for line in text.splitlines():
        words = line.split()
        if suffix == ".obj" and words[:1] == ["mtllib"]:
            names += words[1:]
        elif suffix == ".mtl" and len(words) > 1 and words[0].lower() in _MTL_TEXTURE_KEYS:
            names.append(words[-1])
    return names


def bound_continuous_joints(urdf_path: Path, names: list[str]) -> list[str]:
    """Turn the continuous joints among `names` into revolute ones limited to a turn either way,
    [-2 pi, 2 pi], in the URDF file (rewritten in place), and return their names. The toolkit
    commands joint angles within limits (home margins, IK clamping); a turn either way keeps every
    orientation away from them (one turn, [-pi, pi], would put the Bravo 7's home, which faces
    its base's -x, on a limit). The URDF's effort and velocity limits are kept; a joint without
    them gets 0 for both (new-robot then uses a default speed, and `borrow_missing_efforts` an effort)."""
    robot = parse_urdf_xml(Path(urdf_path))
    bounded = []
    for joint in robot.findall("joint"):
        if joint.get("type") != "continuous" or joint.get("name") not in names:
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:  # no effort is known: 0, which the simulator refuses by name, rather than a guess
            limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
        limit.set("lower", f"{-2 * math.pi:.9f}")
        limit.set("upper", f"{2 * math.pi:.9f}")
        bounded.append(joint.get("name"))
    if bounded:
        write_urdf_xml(urdf_path, robot)
    return bounded


def borrow_missing_efforts(urdf_path: Path, names: list[str]) -> tuple[list[str], float | None]:
    """Give the joints among `names` whose URDF effort limit is missing or 0 the largest effort of
    the others, in the URDF file (rewritten in place); returns their names and that effort.

    Position control in the simulator needs a force limit per joint, and URDFs often leave it off
    continuous joints (the Bravo 7's three wrist and base rolls). The arm's strongest listed joint
    is the nearest thing the file says; with no effort anywhere there is nothing to borrow, and
    the simulator's refusal names the joint."""
    robot = parse_urdf_xml(Path(urdf_path))
    joints = [j for j in robot.findall("joint") if j.get("name") in names and j.get("type") != "fixed"]

    def effort_of(joint: ET.Element) -> float:
        limit = joint.find("limit")
        try:
            return float(limit.get("effort", 0)) if limit is not None else 0.0
        except ValueError:
            return 0.0

    known = [effort_of(j) for j in joints if effort_of(j) > 0]
    missing = [j for j in joints if effort_of(j) <= 0]
    if not missing or not known:
        return [], None
    borrowed = max(known)
    for joint in missing:
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit", velocity="0")
        limit.set("effort", f"{borrowed:g}")
    write_urdf_xml(urdf_path, robot)
    return [j.get("name") for j in missing], borrowed


def point_meshes_at_derived(
    urdf_path: Path, meshes_of: Callable[[ET.Element], Iterable[ET.Element]], derive: Callable[[Path], Path | None], suffix: str
) -> list[str]:
    """Point the `<mesh>` elements `meshes_of` picks in the URDF at `urdf_path` (a copy, rewritten
    in place) at files `derive` writes beside theirs (named `<mesh><suffix>`; None: keep the mesh);
    returns the meshes replaced, as the URDF names them. A mesh several elements share is derived once."""
    robot = parse_urdf_xml(Path(urdf_path))
    derived: dict[str, Path | None] = {}
    for mesh in meshes_of(robot):
        name = mesh.get("filename", "")
        if "://" in name or Path(name).is_absolute() or name.endswith(suffix):
            continue  # a copy's meshes are relative to it (copy_urdf_with_files)
        if name not in derived:
            derived[name] = derive(Path(urdf_path).parent / name)
        if derived[name] is not None:
            mesh.set("filename", Path(name).with_name(derived[name].name).as_posix())
    done = [name for name, file in derived.items() if file is not None]
    if done:
        write_urdf_xml(urdf_path, robot)
    return done
