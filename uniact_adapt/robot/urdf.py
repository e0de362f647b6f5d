"""Finding a spec's URDF and the files it references, and checking the spec against it, in both
Pinocchio and PyBullet.

Both simulators must accept the file: Pinocchio computes kinematics (interfaces, IK) and PyBullet
simulates it, and a spec that names a joint or frame one of them lacks would fail much later.
The XML and the URDF's tree are checked here first, so a broken file is refused with the reason
(line and column, the joint and the link) rather than a parser's "cannot parse".
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from uniact_adapt.config import write_text_atomic
from uniact_adapt.errors import ConfigError
from uniact_adapt.robot.spec import RobotSpec

# URDFs shipped by Python packages, referenced as `<scheme>://<path inside the package data>`.
_PACKAGE_SCHEMES = ("pybullet_data", "example-robot-data")


def _package_file(scheme: str, subpath: str) -> Path:
    if scheme == "pybullet_data":
        import pybullet_data

        return Path(pybullet_data.getDataPath()) / subpath
    import example_robot_data

    # getModelPath returns the installed `robots` folder that holds `subpath`.
    try:
        return Path(example_robot_data.getModelPath(subpath)) / subpath
    except OSError:
        raise ConfigError("robot.yaml", "urdf", f"example-robot-data has no {subpath!r}") from None


def resolve_urdf(reference: str, base_dir: Path) -> Path:
    """The file a spec's `urdf` field points to (relative paths are relative to `base_dir`)."""
    scheme, sep, rest = reference.partition("://")
    if sep and scheme in _PACKAGE_SCHEMES:
        path = _package_file(scheme, rest)
    elif sep:
        raise ConfigError("robot.yaml", "urdf", f"unknown scheme {scheme!r}; allowed: {', '.join(_PACKAGE_SCHEMES)} or a file path")
    else:
        path = Path(reference).expanduser()
        path = path if path.is_absolute() else Path(base_dir) / path
    return path.resolve()


# URDF joint types (urdfdom's); anything else is refused before a parser sees it.
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


def write_urdf_xml(path: Path, root: ET.Element) -> None:
    """Write a URDF's <robot> element to `path` atomically, with the XML declaration."""
    write_text_atomic(Path(path), '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")


def parse_urdf_xml(path: Path) -> ET.Element:
    """A URDF's <robot> element, once its XML parses and its links and joints form one tree."""
    path = Path(path)
    source = str(path)
    try:
        # Comments are kept so that a copy of the file (urdf_import) keeps them too.
        root = ET.parse(path, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))).getroot()
    except ET.ParseError as error:
        line, column = error.position
        reason = str(error).rsplit(": line ", 1)[0]  # expat appends the position, given separately here
        raise ConfigError(source, f"line {line}, column {column}", f"not valid XML ({reason})") from None
    if root.tag != "robot":
        raise ConfigError(source, "", f"the root element is <{root.tag}>; a URDF's is <robot>")
    links = _unique_names(root, "link", source)
    if not links:
        raise ConfigError(source, "", "defines no <link>")
    parent_joint: dict[str, str] = {}  # child link -> the joint that attaches it
    for name, joint in zip(_unique_names(root, "joint", source), root.findall("joint")):
        where = f"joint {name!r}"
        if joint.get("type") not in JOINT_TYPES:
            raise ConfigError(source, where, f"type {joint.get('type')!r} is not one of: {', '.join(JOINT_TYPES)}")
        for end in ("parent", "child"):
            element = joint.find(end)
            link = element.get("link") if element is not None else None
            if link is None:
                raise ConfigError(source, where, f'has no <{end} link="..."/>')
            if link not in links:
                raise ConfigError(source, where, f"{end} link {link!r} is not defined; links: {', '.join(links)}")
        child = joint.find("child").get("link")
        if child in parent_joint:
            raise ConfigError(source, where, f"link {child!r} is already the child of joint {parent_joint[child]!r}; a link has one parent")
        parent_joint[child] = name
    roots = [link for link in links if link not in parent_joint]
    if len(roots) != 1:
        reason = f"links {', '.join(roots)} have no parent joint" if roots else "the joints form a loop"
        raise ConfigError(source, "", f"{reason}; a URDF's links form one tree with one root")
    return root


def _unique_names(root: ET.Element, tag: str, source: str) -> list[str]:
    names: list[str] = []
    for index, element in enumerate(root.findall(tag), start=1):
        name = element.get("name")
        if not name:
            raise ConfigError(source, f"<{tag}> number {index}", 'has no name="..."')
        if name in names:
            raise ConfigError(source, f"{tag} {name!r}", "is defined twice")
        names.append(name)
    return names


# Mesh formats both PyBullet and Pinocchio (assimp) load.
MESH_FORMATS = (".stl", ".obj", ".dae")


@dataclass(frozen=True)
class UrdfFileReference:
    """A file a URDF names in a `filename` attribute: a link's mesh, or a material's texture."""

    element: ET.Element  # the <mesh> or <texture> element, whose `filename` a copy rewrites
    owner: str  # "link 'forearm'" or "material 'grey'", for error messages
    path: Path  # the file, found


def urdf_file_references(root: ET.Element, urdf_path: Path) -> list[UrdfFileReference]:
    """Every file the URDF's links and materials reference, found on disk; a missing one is refused."""
    owners = [(f"link {link.get('name')!r}", link, ("mesh", "texture")) for link in root.findall("link")]
    owners += [(f"material {material.get('name')!r}", material, ("texture",)) for material in root.findall("material")]
    references = []
    for owner, element, tags in owners:
        for tag in tags:
            for named in element.iter(tag):
                reference = named.get("filename")
                if reference is None:
                    if tag == "mesh":
                        raise ConfigError(str(urdf_path), owner, 'a <mesh> has no filename="..."')
                    continue
                if tag == "mesh" and Path(reference).suffix.lower() not in MESH_FORMATS:
                    raise ConfigError(
                        str(urdf_path),
                        owner,
                        f"mesh {reference!r} is not one of the formats both simulators load: {', '.join(MESH_FORMATS)}",
                    )
                references.append(UrdfFileReference(named, owner, _find_referenced_file(reference, urdf_path, owner)))
    return references


def _find_referenced_file(reference: str, urdf_path: Path, owner: str) -> Path:
    """A `filename` as PyBullet and Pinocchio read it: `package://PKG/...`, `file://...`, or a path
    (relative ones are relative to the URDF's folder)."""
    scheme, sep, rest = reference.partition("://")
    if not sep:
        candidates = [urdf_path.parent / reference]
        looked = f"looked for {candidates[0].absolute()}"
    elif scheme == "file":
        candidates, looked = [Path(rest)], f"looked for {rest}"
    elif scheme == "package":
        package, _, inside = rest.partition("/")
        folders = _package_folders(package, urdf_path)
        candidates = [folder / inside for folder in folders]
        looked = (
            f"in package {package!r} at {', '.join(map(str, folders))}"
            if folders
            else f"package {package!r} not found: no folder of that name above the URDF, in example-robot-data or on ROS_PACKAGE_PATH"
        )
    else:
        raise ConfigError(str(urdf_path), owner, f"file {reference!r} has scheme {scheme!r}; allowed: package://, file:// or a path")
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    raise ConfigError(str(urdf_path), owner, f"file {reference!r} not found ({looked})")


def _package_folders(package: str, urdf_path: Path) -> list[Path]:
    """The existing folders `package://PACKAGE/` may stand for: as in ROS, a folder named PACKAGE,
    looked for above the URDF (the usual `PACKAGE/urdf/robot.urdf` layout, or beside it as in
    pybullet_data), in example-robot-data and on ROS_PACKAGE_PATH."""
    places = list(urdf_path.resolve().parents) + _example_robot_data_folders()
    places += [Path(entry) for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if entry]
    folders: list[Path] = []
    for place in places:
        for folder in (place, place / package) if place.name == package else (place / package,):
            if folder.is_dir() and folder.resolve() not in folders:
                folders.append(folder.resolve())
    return folders


def _example_robot_data_folders() -> list[Path]:
    """example-robot-data's `robots` folder and the one above it: its own URDFs say
    `package://example-robot-data/robots/...`, and ROS users write `package://ur_description/...`."""
    import example_robot_data

    try:
        models = Path(example_robot_data.getModelPath("")).resolve()
    except OSError:
        return []
    return [models, models.parent]


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str  # "revolute", "prismatic", "continuous", "fixed" or another Pinocchio joint kind
    lower: float
    upper: float
    velocity: float


@dataclass(frozen=True)
class UrdfInfo:
    """What a URDF defines, read with Pinocchio and cross-checked with PyBullet."""

    path: Path
    root_link: str
    joints: dict[str, UrdfJoint]
    frames: frozenset[str]  # links and joints


@contextlib.contextmanager
def _c_output_to(file) -> Iterator[None]:
    """Point fd 1 and 2 at `file`: C code (PyBullet, urdfdom) writes there, past sys.stdout/stderr."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    os.dup2(file.fileno(), 1)
    os.dup2(file.fileno(), 2)
    try:
        yield
    finally:
        libc.fflush(None)  # C stdio's buffers belong to `file`, not to the restored fds
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)


@contextlib.contextmanager
def quiet_c_output() -> Iterator[None]:
    """PyBullet's C code prints banners and warnings to fd 1 and 2; keep CLI output clean."""
    with open(os.devnull, "w") as devnull, _c_output_to(devnull):
        yield


@dataclass
class CapturedOutput:
    text: str = ""  # filled in when the `captured_c_output` block ends


@contextlib.contextmanager
def captured_c_output() -> Iterator[CapturedOutput]:
    """Like quiet_c_output, but keeps what was printed, so that an error can quote the parser."""
    captured = CapturedOutput()
    with tempfile.TemporaryFile() as file:
        try:
            with _c_output_to(file):
                yield captured
        finally:
            file.seek(0)
            captured.text = file.read().decode(errors="replace")


def urdfdom_reason(printed: str) -> str | None:
    """The first error urdfdom printed ("Error:   Joint [j] is of type REVOLUTE but ...")."""
    match = re.search(r"^Error:\s*(.+)$", printed, re.MULTILINE)
    return match.group(1).strip() if match else None


def pybullet_reason(printed: str) -> str | None:
    """What PyBullet printed about a URDF it refused: its errors, after the warnings that point at a
    line of the file ("robot.urdf:12: invalid mesh filename extension '.xyz'"; the position is
    dropped, as PyBullet read a copy). It prints `b3Error[source,line]:` or `b3Warning[...]:` and
    then the text, often in several pieces."""
    messages = re.findall(r"b3(Error|Warning)\[[^\]]*\]:\n(.*?)(?=b3(?:Error|Warning)\[|\Z)", printed, re.DOTALL)
    pointed = [
        re.sub(r"^\S+:\d+: ", "", " ".join(text.split())) for kind, text in messages if kind == "Warning" and re.match(r"\S+:\d+: ", text)
    ]
    errors = " ".join(" ".join(text.split()) for kind, text in messages if kind == "Error")
    return "; ".join(pointed + [errors] if errors else pointed) or None


def _pybullet_joint_names(path: Path, resolved: ET.Element) -> list[str]:
    """The joints PyBullet finds in the URDF `resolved` (its <robot>, file references made absolute)."""
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / path.name
        copy.write_text(ET.tostring(resolved, encoding="unicode"))
        with captured_c_output() as printed:
            import pybullet as p  # prints its build time on first import

            client = p.connect(p.DIRECT)
            try:
                body = p.loadURDF(str(copy), useFixedBase=True, physicsClientId=client)
                return [
                    p.getJointInfo(body, i, physicsClientId=client)[1].decode() for i in range(p.getNumJoints(body, physicsClientId=client))
                ]
            except p.error as error:
                failure = str(error)  # "Cannot load URDF file."; what PyBullet printed says why
            finally:
                p.disconnect(client)
    raise ConfigError(str(path), "", f"PyBullet cannot load this URDF ({pybullet_reason(printed.text) or failure})")


def _pinocchio_kind(joint_model: pin.JointModel) -> str:
    short = joint_model.shortname()
    # A continuous joint is stored as (cos, sin): two coordinates for one velocity. The names do not
    # tell ("JointModelRevoluteUnaligned" is a bounded hinge about an axis like 0 0 -1).
    if short.startswith("JointModelR") and joint_model.nq == 2 and joint_model.nv == 1:
        return "continuous"
    if short.startswith("JointModelR"):
        return "revolute"
    if short.startswith("JointModelP"):
        return "prismatic"
    return short


def read_urdf(path: Path) -> UrdfInfo:
    """Parse a URDF with Pinocchio and PyBullet; a file either cannot load is refused with its reason."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(str(path), "", "URDF file not found")
    resolved = parse_urdf_xml(path)
    for reference in urdf_file_references(resolved, path):
        # PyBullet gets the files found here: it would not look in example-robot-data or on ROS_PACKAGE_PATH.
        reference.element.set("filename", str(reference.path))
    try:
        with captured_c_output() as printed:
            model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as error:
        reason = urdfdom_reason(printed.text) or str(error).splitlines()[0]
        raise ConfigError(str(path), "", f"Pinocchio cannot parse this URDF ({reason})") from None
    joints = {}
    for joint_id in range(1, model.njoints):
        joint_model = model.joints[joint_id]
        start = joint_model.idx_q
        lower = model.lowerPositionLimit[start] if joint_model.nq == 1 else float("-inf")
        upper = model.upperPositionLimit[start] if joint_model.nq == 1 else float("inf")
        velocity = model.velocityLimit[joint_model.idx_v] if joint_model.nv == 1 else float("inf")
        name = model.names[joint_id]
        joints[name] = UrdfJoint(name, _pinocchio_kind(joint_model), float(lower), float(upper), float(velocity))
    frames = frozenset(frame.name for frame in model.frames)
    pybullet_joints = set(_pybullet_joint_names(path, resolved))
    missing = [name for name in joints if name not in pybullet_joints]
    if missing:
        raise ConfigError(str(path), "", f"PyBullet does not see joints {missing} that Pinocchio parses")
    # Pinocchio folds fixed joints into frames; keep them so errors can say "fixed".
    for frame in model.frames:
        if frame.type == pin.FrameType.FIXED_JOINT:
            joints.setdefault(frame.name, UrdfJoint(frame.name, "fixed", 0.0, 0.0, 0.0))
    root = model.frames[1].name if len(model.frames) > 1 else "universe"
    return UrdfInfo(path=path, root_link=root, joints=joints, frames=frames)


def check_spec_against_urdf(spec: RobotSpec, urdf: UrdfInfo, source: str = "robot.yaml") -> None:
    """Every joint and frame the spec names exists, moves, and has limits inside the URDF's."""
    movable = sorted(name for name, joint in urdf.joints.items() if joint.kind in ("revolute", "prismatic"))

    def joint_error(field: str, name: str) -> ConfigError:
        if name in urdf.joints:
            return ConfigError(
                source, field, f"joint {name!r} is {urdf.joints[name].kind}; only revolute and prismatic joints can be commanded"
            )
        return ConfigError(source, field, f"no joint {name!r} in {urdf.path.name}; movable joints: {', '.join(movable)}")

    tolerance = 1e-6
    for a, arm in enumerate(spec.arms):
        where = f"arms[{a}]"
        for field in ("base_frame", "tcp_frame"):
            frame = getattr(arm, field)
            if frame not in urdf.frames:
                raise ConfigError(source, f"{where}.{field}", f"no link or frame {frame!r} in {urdf.path.name}")
        for j, name in enumerate(arm.joints):
            joint = urdf.joints.get(name)
            if joint is None or joint.kind not in ("revolute", "prismatic"):
                raise joint_error(f"{where}.joints[{j}]", name)
            if arm.lower[j] < joint.lower - tolerance or arm.upper[j] > joint.upper + tolerance:
                raise ConfigError(
                    source,
                    f"{where}.lower/upper[{j}]",
                    f"limits [{arm.lower[j]}, {arm.upper[j]}] of {name} exceed the URDF's [{joint.lower}, {joint.upper}]",
                )
        if arm.gripper:
            for j, name in enumerate(arm.gripper.joints):
                joint = urdf.joints.get(name)
                if joint is None or joint.kind not in ("revolute", "prismatic"):
                    raise joint_error(f"{where}.gripper.joints[{j}]", name)
                for field in ("open", "closed"):
                    value = getattr(arm.gripper, field)[j]
                    if not joint.lower - tolerance <= value <= joint.upper + tolerance:
                        raise ConfigError(
                            source, f"{where}.gripper.{field}[{j}]", f"{value} is outside {name}'s limits [{joint.lower}, {joint.upper}]"
                        )
    for name, value in spec.rest_posture.items():
        joint = urdf.joints.get(name)
        if joint is None or joint.kind not in ("revolute", "prismatic"):
            raise joint_error(f"rest_posture.{name}", name)
        if not joint.lower - tolerance <= value <= joint.upper + tolerance:
            raise ConfigError(source, f"rest_posture.{name}", f"{value} is outside {name}'s limits [{joint.lower}, {joint.upper}]")
    for c, camera in enumerate(spec.cameras):
        if camera.frame != "world" and camera.frame not in urdf.frames:
            raise ConfigError(source, f"cameras[{c}].frame", f"no link or frame {camera.frame!r} in {urdf.path.name} (or use 'world')")
