#!/usr/bin/env python3
"""Generate this project's own URDF of the AIRBOT Play arm with a G2-like parallel gripper.

Writes ``robot_templates/airbot/airbot.urdf`` (robot "airbot") and
``robot_templates/airbot_bimanual/airbot_bimanual.urdf`` (robot "airbot_bimanual"). Only public
kinematic facts are used (``shared/reference/airbot-play.md``); geometry is primitive cylinders and
boxes. Needs numpy only; ``--find-home`` additionally needs Pinocchio.

Conventions
-----------
* Kinematics: modified DH (Craig), T_i = RotX(alpha) TransX(a) RotZ(q + theta0) TransZ(d). Because
  RotZ(q) commutes with RotZ(theta0) TransZ(d), joint i's URDF ``<origin>`` is the constant
  RotX(alpha) TransX(a) RotZ(theta0) TransZ(d) and its axis is ``0 0 1``; URDF q equals DH q.
  The rotation is turned into URDF rpy (R = Rz(yaw) Ry(pitch) Rx(roll)) numerically and checked by
  rebuilding it.
* Tool: ``gripper_base`` sits on the bare flange, 0.0865 m along link6 z, with link6's orientation.
  The TCP frame ``tcp`` is the G2 fingertip centre, 0.2466 m along link6 z from link6's origin. Its
  orientation equals link6's: z = approach direction (link6 z), x = finger opening direction
  (link6 x), y = z cross x. (The vendor's own tool frame uses x = approach; ours does not.)
* Fingers: ``finger_left_joint`` moves ``finger_left`` along +x of the TCP, ``finger_right_joint``
  moves ``finger_right`` along -x; each is prismatic in [0, 0.036] m, 0 = closed (pads touching),
  0.036 = fully open (72 mm gap). No ``<mimic>``: command each finger.
* Inertials: each link's centre of mass is put at the middle of its segment (origin to next joint
  origin; the joint housing for links whose next joint shares their origin); the inertia tensor is
  that of its solid primitives (mass split by volume) about that point. Frame-only links get
  1e-3 kg and a tiny diagonal inertia (PyBullet would give a link without ``<inertial>`` 1 kg).
* Bimanual: root link ``world``; two copies with every link/joint name prefixed ``left_`` /
  ``right_``; left base at (0, +0.25, 0), right base at (0, -0.25, 0), both unrotated (facing +x).

Floats are written with ``%.9g`` after snapping |x| < 1e-12 to 0, so reruns reproduce the files
byte for byte. Run ``python tools/make_airbot_urdf.py`` from anywhere.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
SINGLE_REL = Path("robot_templates/airbot/airbot.urdf")
BIMANUAL_REL = Path("robot_templates/airbot_bimanual/airbot_bimanual.urdf")

PI = math.pi
# (alpha, a, d, theta0, lower, upper, effort, velocity) per joint, modified DH (Craig).
DH = [
    (0.0, 0.0, 0.1127, 0.0, -PI, 2.0944, 18.0, 3.14),
    (PI / 2, 0.0, 0.0, 2.754863, -2.9671, 0.17453, 18.0, 3.14),
    (0.0, 0.27009, 0.0, 1.957526, -0.087266, PI, 18.0, 3.14),
    (-PI / 2, 0.0, 0.29015, -PI / 2, -3.0107, 3.0107, 3.0, 6.28),
    (PI / 2, 0.0, 0.0, 0.0, -1.7628, 1.7628, 3.0, 6.28),
    (-PI / 2, 0.0, 0.0, 0.0, -3.0107, 3.0107, 3.0, 6.28),
]
FLANGE_Z = 0.0865  # bare flange, along link6 z
TCP_Z = 0.2466  # G2 fingertip centre, along link6 z
GRIPPER_BODY_END_Z = 0.19  # end of the gripper body box / finger roots, along link6 z
FINGER_TIP_Z = TCP_Z + 0.01  # fingertips reach 1 cm past the TCP
FINGER_STROKE = 0.036  # per finger
FINGER_EFFORT = 20.0
FINGER_VELOCITY = 0.2
MASSES = {
    "base_link": 0.6735,
    "link1": 0.607,
    "link2": 0.918,
    "link3": 0.700,
    "link4": 0.359,
    "link5": 0.403,
    "link6": 0.110,
    "gripper_base": 0.488,
    "finger_left": 0.054,
    "finger_right": 0.054,
}
FRAME_MASS = 1e-3
FRAME_INERTIA = 1e-9
BIMANUAL_BASES = {"left_": (0.0, 0.25, 0.0), "right_": (0.0, -0.25, 0.0)}

# Home posture for top-down grasping (joint1..joint6, rad): TCP at (0.28, 0, 0.12) in base_link,
# TCP z pointing down (-z of base), finger opening axis (TCP x) along +y of base. Found with
# Pinocchio damped-least-squares IK from several seeds (``--find-home``), keeping the solution
# with the largest joint-limit margin.
HOME_Q = (0.0, -1.148117, 1.092891, -1.570796, 1.515571, -1.570796)
HOME_TCP_POS = (0.28, 0.0, 0.12)
HOME_TCP_ROT = ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0))  # columns: x=+y, y=+x, z=-z

MATERIALS = {
    "airbot_grey": (0.55, 0.57, 0.6, 1.0),
    "airbot_white": (0.92, 0.92, 0.9, 1.0),
    "airbot_dark": (0.15, 0.15, 0.17, 1.0),
}


# ----------------------------------------------------------------------------- math helpers
def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy with R = Rz(yaw) Ry(pitch) Rx(roll); verified by rebuilding."""
    cp = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cp)
    if cp > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything into roll
        yaw = 0.0
        roll = math.atan2(-R[1, 2], R[1, 1])
    rpy = tuple(_snap(v) for v in (roll, pitch, yaw))
    err = np.abs(rpy_to_matrix(rpy) - R).max()
    if err > 1e-9:
        raise AssertionError(f"rpy conversion failed (err {err:.3g})")
    return rpy


def align_z(v) -> np.ndarray:
    """A rotation whose z column is the unit vector along v (x chosen deterministically)."""
    z = np.asarray(v, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - z * (helper @ z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def dh_origin(alpha: float, a: float, d: float, theta0: float) -> tuple[np.ndarray, np.ndarray]:
    """RotX(alpha) TransX(a) RotZ(theta0) TransZ(d) as (R, p)."""
    R = rot_x(alpha) @ rot_z(theta0)
    p = rot_x(alpha) @ np.array([a, 0.0, 0.0]) + R @ np.array([0.0, 0.0, d])
    return R, p


def fk_numpy(q) -> list[np.ndarray]:
    """4x4 poses of link1..link6 and tcp in base_link for joint1..joint6 = q (DH directly)."""
    T = np.eye(4)
    out = []
    for qi, (alpha, a, d, theta0, *_rest) in zip(q, DH):
        Ti = np.eye(4)
        Ti[:3, :3] = rot_x(alpha) @ rot_z(qi + theta0)
        Ti[:3, 3] = rot_x(alpha) @ np.array([a, 0.0, 0.0]) + Ti[:3, :3] @ np.array([0.0, 0.0, d])
        T = T @ Ti
        out.append(T.copy())
    tcp = np.eye(4)
    tcp[2, 3] = TCP_Z
    out.append(T @ tcp)
    return out


# ----------------------------------------------------------------------------- formatting
def _snap(x: float) -> float:
    x = float(x)
    return 0.0 if abs(x) < 1e-12 else x


def f(x: float) -> str:
    s = f"{_snap(x):.9g}"
    return "0" if s in ("-0", "0") else s


def fv(v) -> str:
    return " ".join(f(x) for x in v)


# ----------------------------------------------------------------------------- primitives
class Prim:
    """A solid primitive in a link frame: kind 'cylinder' (radius, length) or 'box' (sx, sy, sz)."""

    def __init__(self, kind, dims, xyz, R=None, material="airbot_white"):
        self.kind = kind
        self.dims = tuple(float(x) for x in dims)
        self.xyz = np.asarray(xyz, dtype=float)
        self.R = np.eye(3) if R is None else np.asarray(R, dtype=float)
        self.rpy = matrix_to_rpy(self.R)
        self.material = material

    def volume(self) -> float:
        if self.kind == "cylinder":
            r, h = self.dims
            return math.pi * r * r * h
        sx, sy, sz = self.dims
        return sx * sy * sz

    def inertia_local(self, m: float) -> np.ndarray:
        if self.kind == "cylinder":
            r, h = self.dims
            ixx = m * (3 * r * r + h * h) / 12.0
            return np.diag([ixx, ixx, m * r * r / 2.0])
        sx, sy, sz = self.dims
        return np.diag([m * (sy**2 + sz**2), m * (sx**2 + sz**2), m * (sx**2 + sy**2)]) / 12.0

    def geometry_xml(self) -> str:
        if self.kind == "cylinder":
            return f'<cylinder radius="{f(self.dims[0])}" length="{f(self.dims[1])}"/>'
        return f'<box size="{fv(self.dims)}"/>'


def cylinder_between(p0, p1, radius, material="airbot_white") -> Prim:
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    return Prim("cylinder", (radius, np.linalg.norm(p1 - p0)), (p0 + p1) / 2, align_z(p1 - p0), material)


def housing(radius, length, material="airbot_grey") -> Prim:
    return Prim("cylinder", (radius, length), (0.0, 0.0, 0.0), None, material)


def composite_inertia(prims, mass, com) -> np.ndarray:
    """Inertia of the primitives (mass split by volume) about the point com, link axes."""
    vols = np.array([p.volume() for p in prims])
    inertia = np.zeros((3, 3))
    for p, v in zip(prims, vols):
        m = mass * v / vols.sum()
        d = p.xyz - com
        inertia += p.R @ p.inertia_local(m) @ p.R.T + m * ((d @ d) * np.eye(3) - np.outer(d, d))
    return inertia


# ----------------------------------------------------------------------------- robot description
def _joint_origins():
    return [dh_origin(alpha, a, d, theta0) for alpha, a, d, theta0, *_rest in DH]


def arm_links():
    """[(name, prims, com)] in tree order."""
    origins = _joint_origins()
    nxt = [p for _R, p in origins]  # joint i origin expressed in link i-1 (base_link for i=1)
    zero = np.zeros(3)
    links = []
    # base_link: plate + column up to below the J1 housing.
    base = [
        Prim("cylinder", (0.065, 0.02), (0.0, 0.0, 0.01), None, "airbot_dark"),
        cylinder_between(zero, nxt[0] - np.array([0.0, 0.0, 0.045]), 0.05, "airbot_white"),
    ]
    links.append(("base_link", base, nxt[0] / 2))
    radii = [(0.045, 0.09, 0.0), (0.045, 0.10, 0.035), (0.04, 0.08, 0.03), (0.034, 0.07, 0.0), (0.033, 0.068, 0.0), (0.032, 0.04, 0.028)]
    for i in range(6):
        name = f"link{i + 1}"
        h_r, h_len, seg_r = radii[i]
        prims = [housing(h_r, h_len)]
        end = nxt[i + 1] if i < 5 else np.array([0.0, 0.0, FLANGE_Z])
        if np.linalg.norm(end) > 1e-9:
            prims.append(cylinder_between(zero, end, seg_r, "airbot_white"))
        links.append((name, prims, end / 2))
    body_len = GRIPPER_BODY_END_Z - FLANGE_Z
    gb = [Prim("box", (0.1, 0.05, body_len), (0.0, 0.0, body_len / 2), None, "airbot_dark")]
    links.append(("gripper_base", gb, gb[0].xyz))
    finger_len = FINGER_TIP_Z - GRIPPER_BODY_END_Z
    for name, sign in (("finger_left", 1.0), ("finger_right", -1.0)):
        fp = [Prim("box", (0.012, 0.02, finger_len), (sign * 0.006, 0.0, finger_len / 2), None, "airbot_grey")]
        links.append((name, fp, fp[0].xyz))
    return links


def arm_joints():
    """[(name, type, parent, child, R, xyz, axis, limit)] in tree order."""
    joints = []
    parent = "base_link"
    for i, (R, p) in enumerate(_joint_origins()):
        _a, _b, _c, _d, lo, hi, effort, vel = DH[i]
        joints.append((f"joint{i + 1}", "revolute", parent, f"link{i + 1}", R, p, (0, 0, 1), (lo, hi, effort, vel)))
        parent = f"link{i + 1}"
    eye = np.eye(3)
    joints.append(("gripper_mount", "fixed", "link6", "gripper_base", eye, np.array([0, 0, FLANGE_Z]), None, None))
    root = np.array([0.0, 0.0, GRIPPER_BODY_END_Z - FLANGE_Z])
    flim = (0.0, FINGER_STROKE, FINGER_EFFORT, FINGER_VELOCITY)
    joints.append(("finger_left_joint", "prismatic", "gripper_base", "finger_left", eye, root, (1, 0, 0), flim))
    joints.append(("finger_right_joint", "prismatic", "gripper_base", "finger_right", eye, root, (-1, 0, 0), flim))
    joints.append(("tcp_joint", "fixed", "gripper_base", "tcp", eye, np.array([0, 0, TCP_Z - FLANGE_Z]), None, None))
    return joints


def _inertial_xml(mass, com, inertia, ind):
    return [
        f"{ind}<inertial>",
        f'{ind}  <origin xyz="{fv(com)}" rpy="0 0 0"/>',
        f'{ind}  <mass value="{f(mass)}"/>',
        f'{ind}  <inertia ixx="{f(inertia[0, 0])}" ixy="{f(inertia[0, 1])}" ixz="{f(inertia[0, 2])}" '
        f'iyy="{f(inertia[1, 1])}" iyz="{f(inertia[1, 2])}" izz="{f(inertia[2, 2])}"/>',
        f"{ind}</inertial>",
    ]


def _frame_link_xml(name, ind="  ", comment=None):
    lines = [f"{ind}<!-- {comment} -->"] if comment else []
    lines.append(f'{ind}<link name="{name}">')
    lines += _inertial_xml(FRAME_MASS, np.zeros(3), np.eye(3) * FRAME_INERTIA, ind + "  ")
    lines.append(f"{ind}</link>")
    return lines


def _link_xml(name, prims, com, mass, prefix, ind="  "):
    lines = [f'{ind}<link name="{prefix}{name}">']
    lines += _inertial_xml(mass, com, composite_inertia(prims, mass, com), ind + "  ")
    for tag in ("visual", "collision"):
        for p in prims:
            lines.append(f"{ind}  <{tag}>")
            lines.append(f'{ind}    <origin xyz="{fv(p.xyz)}" rpy="{fv(p.rpy)}"/>')
            lines.append(f"{ind}    <geometry>{p.geometry_xml()}</geometry>")
            if tag == "visual":
                lines.append(f'{ind}    <material name="{p.material}"/>')
            lines.append(f"{ind}  </{tag}>")
    if name.startswith("finger_"):
        lines += [
            f"{ind}  <contact>",
            f'{ind}    <lateral_friction value="1.5"/>',
            f'{ind}    <spinning_friction value="0.002"/>',
            f"{ind}  </contact>",
        ]
    lines.append(f"{ind}</link>")
    return lines


def _joint_xml(j, prefix, ind="  "):
    name, jtype, parent, child, R, xyz, axis, limit = j
    lines = [f'{ind}<joint name="{prefix}{name}" type="{jtype}">']
    lines.append(f'{ind}  <parent link="{prefix}{parent}"/>')
    lines.append(f'{ind}  <child link="{prefix}{child}"/>')
    lines.append(f'{ind}  <origin xyz="{fv(xyz)}" rpy="{fv(matrix_to_rpy(R))}"/>')
    if axis is not None:
        lines.append(f'{ind}  <axis xyz="{fv(axis)}"/>')
    if limit is not None:
        lo, hi, effort, vel = limit
        lines.append(f'{ind}  <limit lower="{f(lo)}" upper="{f(hi)}" effort="{f(effort)}" velocity="{f(vel)}"/>')
    lines.append(f"{ind}</joint>")
    return lines


TCP_COMMENT = (
    "tcp: G2 fingertip centre, 0.2466 m along link6 z from link6's origin. "
    "Orientation = link6's: z = approach direction, x = finger opening direction "
    "(finger_left moves along +x, finger_right along -x), y = z cross x."
)


def arm_body_xml(prefix="") -> list[str]:
    lines = []
    for name, prims, com in arm_links():
        lines += _link_xml(name, prims, com, MASSES[name], prefix)
    lines += _frame_link_xml(f"{prefix}tcp", comment=TCP_COMMENT)
    for j in arm_joints():
        lines += _joint_xml(j, prefix)
    return lines


def _header(robot: str, extra: str) -> list[str]:
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by tools/make_airbot_urdf.py; do not edit by hand. -->",
        "<!-- AIRBOT Play 6-DoF arm + G2-like parallel gripper, this project's own primitive-geometry"
        " model from public kinematic facts (modified DH, Craig). -->",
        f"<!-- {extra} -->",
        "<!-- Fingers: prismatic 0 (closed) .. 0.036 m (open) each, no mimic: command both. -->",
        f'<robot name="{robot}">',
    ]
    for name, rgba in MATERIALS.items():
        lines.append(f'  <material name="{name}"><color rgba="{fv(rgba)}"/></material>')
    return lines


def single_urdf() -> str:
    lines = _header("airbot", TCP_COMMENT)
    lines += arm_body_xml("")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def bimanual_urdf() -> str:
    lines = _header(
        "airbot_bimanual",
        "Two arms, names prefixed left_/right_; left base at (0, +0.25, 0), right base at (0, -0.25, 0), both facing +x. " + TCP_COMMENT,
    )
    lines += _frame_link_xml("world")
    for prefix, xyz in BIMANUAL_BASES.items():
        lines += [
            f'  <joint name="{prefix}base_joint" type="fixed">',
            '    <parent link="world"/>',
            f'    <child link="{prefix}base_link"/>',
            f'    <origin xyz="{fv(xyz)}" rpy="0 0 0"/>',
            "  </joint>",
        ]
        lines += arm_body_xml(prefix)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def render() -> dict[Path, str]:
    """Relative path -> file text for every generated file."""
    return {SINGLE_REL: single_urdf(), BIMANUAL_REL: bimanual_urdf()}


def generate(root: Path | str = REPO_ROOT) -> list[Path]:
    """Write the URDFs under root (the repository root by default); returns the written paths."""
    written = []
    for rel, text in render().items():
        path = Path(root) / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8", newline="\n")
        written.append(path)
    return written


# ----------------------------------------------------------------------------- home posture
def dls_ik(model, data, frame_id, target, q0, iters: int = 300, damping: float = 1e-6, tol: float = 1e-10):
    """Pinocchio damped-least-squares IK of one frame to the SE3 target, clipped to joint limits.

    Returns (q, error_norm); error_norm is the norm of log6(target^-1 * frame pose)."""
    import pinocchio as pin

    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    q = np.clip(np.asarray(q0, dtype=float).copy(), lo, hi)
    err_norm = np.inf
    for _ in range(iters):
        pin.framesForwardKinematics(model, data, q)
        dM = target.actInv(data.oMf[frame_id])
        err = pin.log6(dM).vector
        err_norm = float(np.linalg.norm(err))
        if err_norm < tol:
            break
        J = pin.Jlog6(dM) @ pin.computeFrameJacobian(model, data, q, frame_id, pin.LOCAL)
        dq = -J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)
        q = np.clip(pin.integrate(model, q, dq), lo, hi)
    pin.framesForwardKinematics(model, data, q)
    return q, float(np.linalg.norm(pin.log6(target.actInv(data.oMf[frame_id])).vector))


def find_home(urdf_path: Path | str | None = None, seeds: int = 24, verbose: bool = True):
    """Pinocchio DLS IK for the home pose from several seeds; returns the arm q (6) with the largest
    joint-limit margin."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf_path or REPO_ROOT / SINGLE_REL))
    data = model.createData()
    fid = model.getFrameId("tcp")
    target = pin.SE3(np.array(HOME_TCP_ROT, dtype=float), np.array(HOME_TCP_POS))
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    rng = np.random.default_rng(0)
    best, best_margin = None, -np.inf
    for k in range(seeds):
        q0 = pin.neutral(model) if k == 0 else lo + (hi - lo) * rng.random(model.nq)
        q, err = dls_ik(model, data, fid, target, q0)
        if err > 1e-8:
            continue
        arm = q[:6]
        margin = float(np.min(np.minimum(arm - lo[:6], hi[:6] - arm)))
        if margin > best_margin + 1e-6:
            best, best_margin = arm.copy(), margin
    if verbose and best is not None:
        print(f"find_home: best margin {best_margin:.3f} rad")
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO_ROOT, help="root to write robot_templates/... under")
    ap.add_argument("--find-home", action="store_true", help="re-run the Pinocchio IK for HOME_Q")
    args = ap.parse_args(argv)
    for path in generate(args.out):
        print(f"wrote {path}")
    q = HOME_Q
    if args.find_home:
        q = tuple(_snap(round(float(x), 6)) for x in find_home(Path(args.out) / SINGLE_REL))
    T = fk_numpy(q)[-1]
    print("HOME_Q = (" + ", ".join(f(x) for x in q) + ")")
    print(f"HOME_Q min joint-limit margin {min(min(x - d[4], d[5] - x) for x, d in zip(q, DH)):.3f} rad")
    print(f"HOME tcp position {fv(np.round(T[:3, 3], 6))}, tcp z axis {fv(np.round(T[:3, 2], 6))}, tcp x axis {fv(np.round(T[:3, 0], 6))}")


if __name__ == "__main__":
    main()
