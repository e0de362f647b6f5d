"""Tests of the generated AIRBOT Play URDFs (tools/make_airbot_urdf.py)."""

from __future__ import annotations

import importlib.util
import math
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest
from conftest import load_script

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "tools" / "make_airbot_urdf.py"
ARM_SCRIPT = REPO / "tools" / "make_arm_with_gripper.py"
SINGLE = REPO / "robot_templates" / "airbot" / "airbot.urdf"
BIMANUAL = REPO / "robot_templates" / "airbot_bimanual" / "airbot_bimanual.urdf"

LISTED_MASSES = [0.6735, 0.607, 0.918, 0.700, 0.359, 0.403, 0.110, 0.488, 0.054, 0.054]
ARM_LINKS = ["base_link"] + [f"link{i}" for i in range(1, 7)] + ["gripper_base", "finger_left", "finger_right", "tcp"]
ARM_JOINTS = [f"joint{i}" for i in range(1, 7)] + ["gripper_mount", "finger_left_joint", "finger_right_joint", "tcp_joint"]
# Top-down TCP orientation: z = -z_base (approach down), x (finger opening) = +y_base, y = +x_base.
TOP_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@pytest.fixture(scope="module")
def mk():
    spec = importlib.util.spec_from_file_location("make_airbot_urdf", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def arm():
    model = pin.buildModelFromUrdf(str(SINGLE))
    return model, model.createData()


@pytest.fixture
def bullet():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def q_of(model, values: dict[str, float]) -> np.ndarray:
    q = pin.neutral(model)
    for name, v in values.items():
        q[model.joints[model.getJointId(name)].idx_q] = v
    return q


def arm_q(model, q6, fingers=(0.0, 0.0)) -> np.ndarray:
    names = [f"joint{i}" for i in range(1, 7)] + ["finger_left_joint", "finger_right_joint"]
    return q_of(model, dict(zip(names, list(q6) + list(fingers))))


def frame(model, data, name) -> pin.SE3:
    return data.oMf[model.getFrameId(name)]


def rot_err(R_a, R_b) -> float:
    return float(np.linalg.norm(pin.log3(R_a.T @ R_b)))


# ----------------------------------------------------------------------------- generation
@pytest.fixture(scope="module")
def fresh_render(tmp_path_factory) -> Path:
    """A root holding every URDF the two generator scripts write, rendered now."""
    root = tmp_path_factory.mktemp("fresh")
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.syspath_prepend(str(REPO / "tools"))  # the arm script imports the AIRBOT generator's pieces
        airbot = load_script(SCRIPT, monkeypatch)
        arms = load_script(ARM_SCRIPT, monkeypatch)
        written = airbot.generate(root) + arms.generate(root)
    assert len(written) == 2 + len(arms.ARMS)
    return root


def committed_urdfs(root: Path) -> set[Path]:
    return {path.relative_to(root) for path in root.glob("robot_templates/*/*.urdf")}


def stale_urdfs(committed_root: Path, fresh_root: Path) -> list[str]:
    """Each template URDF under committed_root that differs from the fresh render, byte for byte."""
    committed, fresh = committed_urdfs(committed_root), committed_urdfs(fresh_root)
    return (
        [f"{rel}: no generator writes it" for rel in sorted(committed - fresh)]
        + [f"{rel}: generated but not committed" for rel in sorted(fresh - committed)]
        + [
            f"{rel}: differs from a fresh render"
            for rel in sorted(committed & fresh)
            if (committed_root / rel).read_bytes() != (fresh_root / rel).read_bytes()
        ]
    )


def test_repo_urdfs_match_generator(fresh_render):
    assert len(committed_urdfs(REPO)) == 6  # airbot, airbot_bimanual and the four generated arms
    stale = stale_urdfs(REPO, fresh_render)
    assert not stale, f"{'; '.join(stale)}: rerun tools/{SCRIPT.name} and tools/{ARM_SCRIPT.name}"


def test_urdf_comparison_reports_an_edited_missing_or_extra_file(fresh_render, tmp_path):
    """The check above is only worth something if it fails: on copies of the committed files,
    one edited character, one file deleted and one added are each reported."""
    for rel in committed_urdfs(REPO):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(REPO / rel, tmp_path / rel)
    assert stale_urdfs(tmp_path, fresh_render) == []
    edited = tmp_path / "robot_templates" / "xarm6" / "xarm6.urdf"
    edited.write_text(edited.read_text().replace('<robot name="xarm6">', '<robot name="xarm7">', 1))
    (tmp_path / "robot_templates" / "airbot" / "airbot.urdf").unlink()
    shutil.copytree(tmp_path / "robot_templates" / "z1", tmp_path / "robot_templates" / "z1_copy")
    (tmp_path / "robot_templates" / "z1_copy" / "z1.urdf").rename(tmp_path / "robot_templates" / "z1_copy" / "z1_copy.urdf")
    assert stale_urdfs(tmp_path, fresh_render) == [
        "robot_templates/z1_copy/z1_copy.urdf: no generator writes it",
        "robot_templates/airbot/airbot.urdf: generated but not committed",
        "robot_templates/xarm6/xarm6.urdf: differs from a fresh render",
    ]


def test_structure_names_and_inertials():
    for path, prefixes, root in ((SINGLE, [""], "base_link"), (BIMANUAL, ["left_", "right_"], "world")):
        robot = ET.parse(path).getroot()
        assert robot.get("name") == ("airbot" if path == SINGLE else "airbot_bimanual")
        links = {link.get("name"): link for link in robot.findall("link")}
        joints = {j.get("name"): j for j in robot.findall("joint")}
        want_links = {pre + n for pre in prefixes for n in ARM_LINKS} | ({"world"} if root == "world" else set())
        assert set(links) == want_links
        for pre in prefixes:
            for n in ARM_JOINTS:
                assert pre + n in joints
            for i in range(1, 7):
                j = joints[f"{pre}joint{i}"]
                assert j.get("type") == "revolute"
                assert [float(x) for x in j.find("axis").get("xyz").split()] == [0, 0, 1]
            for n, axis in (("finger_left_joint", [1, 0, 0]), ("finger_right_joint", [-1, 0, 0])):
                j = joints[pre + n]
                assert j.get("type") == "prismatic"
                assert [float(x) for x in j.find("axis").get("xyz").split()] == axis
                lim = j.find("limit")
                assert float(lim.get("lower")) == 0.0 and float(lim.get("upper")) == pytest.approx(0.036)
            assert joints[pre + "gripper_mount"].get("type") == "fixed"
            assert joints[pre + "tcp_joint"].find("child").get("link") == pre + "tcp"
        assert not list(robot.iter("mimic"))
        for name, link in links.items():
            inertial = link.find("inertial")
            assert inertial is not None, f"{name} has no <inertial>"
            assert float(inertial.find("mass").get("value")) > 0
            inertia = inertial.find("inertia")
            M = np.array(
                [[float(inertia.get(a)) for a in row] for row in (("ixx", "ixy", "ixz"), ("ixy", "iyy", "iyz"), ("ixz", "iyz", "izz"))]
            )
            ev = np.linalg.eigvalsh(M)
            assert ev.min() > 0, name
            assert ev.max() <= ev.sum() - ev.max() + 1e-12, f"{name}: inertia violates triangle inequality"
            assert {c.tag for c in link} <= {"inertial", "visual", "collision", "contact"}
        # primitives only
        kinds = {g[0].tag for g in robot.iter("geometry")}
        assert kinds <= {"cylinder", "box"}


def test_total_mass_in_pybullet(bullet):
    body = p.loadURDF(str(SINGLE), useFixedBase=False, physicsClientId=bullet)  # fixed base reports 0 kg
    n = p.getNumJoints(body, physicsClientId=bullet)
    masses = [p.getDynamicsInfo(body, i, physicsClientId=bullet)[0] for i in range(-1, n)]
    assert sum(masses) == pytest.approx(sum(LISTED_MASSES), abs=0.01)
    assert min(masses) > 0
    assert max(masses[1:]) < 1.0  # no link silently defaulted to 1 kg
    bi = p.loadURDF(str(BIMANUAL), useFixedBase=False, physicsClientId=bullet)
    nb = p.getNumJoints(bi, physicsClientId=bullet)
    total = sum(p.getDynamicsInfo(bi, i, physicsClientId=bullet)[0] for i in range(-1, nb))
    assert total == pytest.approx(2 * sum(LISTED_MASSES), abs=0.01)


# ----------------------------------------------------------------------------- FK agreement
def _compare_fk(path: Path, n_configs: int, seed: int, cid) -> float:
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=cid)
    n = p.getNumJoints(body, physicsClientId=cid)
    info = [p.getJointInfo(body, i, physicsClientId=cid) for i in range(n)]
    name_to_index = {inf[1].decode(): i for i, inf in enumerate(info)}
    link_names = [inf[12].decode() for inf in info]
    movable = [model.names[j] for j in range(1, model.njoints)]
    assert len(movable) == sum(inf[2] != p.JOINT_FIXED for inf in info)
    base_name = p.getBodyInfo(body, physicsClientId=cid)[0].decode()
    inertial = p.getDynamicsInfo(body, -1, physicsClientId=cid)[3:5]
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n_configs):
        q = lo + (hi - lo) * rng.random(model.nq)
        for name in movable:
            p.resetJointState(body, name_to_index[name], float(q[model.joints[model.getJointId(name)].idx_q]), physicsClientId=cid)
        pin.framesForwardKinematics(model, data, q)
        poses = {}
        for i in range(n):
            pos, orn = p.getLinkState(body, i, computeForwardKinematics=True, physicsClientId=cid)[4:6]
            poses[link_names[i]] = (pos, orn)
        bpos, born = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        poses[base_name] = p.multiplyTransforms(bpos, born, *p.invertTransform(*inertial))
        assert len(poses) == n + 1
        for name, (pos, orn) in poses.items():
            M = frame(model, data, name)
            R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            worst = max(worst, float(np.abs(np.array(pos) - M.translation).max()), float(np.abs(R - M.rotation).max()))
    return worst


def test_pinocchio_pybullet_fk_agree_single(bullet):
    assert _compare_fk(SINGLE, 100, seed=0, cid=bullet) < 1e-6


def test_pinocchio_pybullet_fk_agree_bimanual(bullet):
    assert _compare_fk(BIMANUAL, 25, seed=1, cid=bullet) < 1e-6


def test_urdf_encodes_the_dh_table(mk, arm):
    """Pinocchio FK of the URDF equals the script's direct modified-DH product."""
    model, data = arm
    rng = np.random.default_rng(2)
    lo, hi = model.lowerPositionLimit[:6], model.upperPositionLimit[:6]
    for _ in range(50):
        q6 = lo + (hi - lo) * rng.random(6)
        pin.framesForwardKinematics(model, data, arm_q(model, q6))
        for name, T in zip([f"link{i}" for i in range(1, 7)] + ["tcp"], mk.fk_numpy(q6)):
            M = frame(model, data, name)
            assert np.allclose(M.translation, T[:3, 3], atol=1e-7)
            assert np.allclose(M.rotation, T[:3, :3], atol=1e-7)


def test_bimanual_bases_and_prefixes():
    model = pin.buildModelFromUrdf(str(BIMANUAL))
    data = model.createData()
    single = pin.buildModelFromUrdf(str(SINGLE))
    sdata = single.createData()
    assert model.nq == 2 * single.nq
    rng = np.random.default_rng(3)
    q6 = single.lowerPositionLimit[:6] + (single.upperPositionLimit[:6] - single.lowerPositionLimit[:6]) * rng.random(6)
    pin.framesForwardKinematics(single, sdata, arm_q(single, q6))
    names = [f"joint{i}" for i in range(1, 7)]
    q = q_of(model, {pre + n: v for pre in ("left_", "right_") for n, v in zip(names, q6)})
    pin.framesForwardKinematics(model, data, q)
    for pre, y in (("left_", 0.25), ("right_", -0.25)):
        base = frame(model, data, pre + "base_link")
        assert np.allclose(base.translation, [0, y, 0]) and np.allclose(base.rotation, np.eye(3))
        tcp = frame(model, data, pre + "tcp")
        ref = frame(single, sdata, "tcp")
        assert np.allclose(tcp.translation, ref.translation + [0, y, 0], atol=1e-9)
        assert np.allclose(tcp.rotation, ref.rotation, atol=1e-9)
    for n in ("left_joint1", "right_finger_left_joint", "left_tcp", "right_gripper_base"):
        assert model.existFrame(n)


# ----------------------------------------------------------------------------- geometry facts
def test_q0_tcp_position_fact(arm):
    model, data = arm
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    tcp = frame(model, data, "tcp")
    assert np.linalg.norm(tcp.translation - [0.287, 0.0, 0.215]) < 0.015
    # folded: elbow (joint3) behind and above the shoulder, TCP approach along +x of the base
    elbow = frame(model, data, "link3").translation
    assert elbow[0] < -0.2 and elbow[2] > 0.2
    assert np.allclose(tcp.rotation[:, 2], [1, 0, 0], atol=1e-6)
    assert np.allclose(tcp.rotation, frame(model, data, "link6").rotation, atol=1e-12)  # TCP axes = link6 axes


def test_fingers_open_along_tcp_x(arm):
    model, data = arm
    for opening in (0.0, 0.02, 0.036):
        pin.framesForwardKinematics(model, data, arm_q(model, [0.3, -1.0, 1.0, 0.5, 0.4, 0.3], (opening, opening)))
        tcp = frame(model, data, "tcp")
        left = tcp.actInv(frame(model, data, "finger_left")).translation
        right = tcp.actInv(frame(model, data, "finger_right")).translation
        assert np.allclose(left[:2], [opening, 0.0], atol=1e-12)
        assert np.allclose(right[:2], [-opening, 0.0], atol=1e-12)
        assert left[2] == pytest.approx(0.19 - 0.2466, abs=1e-9)  # finger roots at the gripper body end


def test_reach_and_link_lengths(mk, arm):
    model, data = arm
    rng = np.random.default_rng(4)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    n = 20000
    flange_reach, tcp_reach = np.empty(n), np.empty(n)
    for k in range(n):
        pin.framesForwardKinematics(model, data, lo + (hi - lo) * rng.random(model.nq))
        j2, j3, w4, w5, w6 = (frame(model, data, nm).translation for nm in ("link2", "link3", "link4", "link5", "link6"))
        flange, tcp = frame(model, data, "gripper_base").translation, frame(model, data, "tcp").translation
        if k < 200:
            assert np.linalg.norm(j2 - [0, 0, 0.1127]) < 1e-9
            assert np.linalg.norm(j3 - j2) == pytest.approx(0.27009, abs=1e-7)
            assert np.linalg.norm(w4 - j3) == pytest.approx(0.29015, abs=1e-7)
            assert np.linalg.norm(w5 - w4) < 1e-9 and np.linalg.norm(w6 - w4) < 1e-9  # spherical wrist
            assert np.linalg.norm(flange - w6) == pytest.approx(0.0865, abs=1e-7)
            assert np.linalg.norm(tcp - w6) == pytest.approx(0.2466, abs=1e-7)
        flange_reach[k] = np.linalg.norm(flange - j2)
        tcp_reach[k] = np.linalg.norm(tcp - j2)
    # vendor: 647 mm maximum reach = 0.27009 + 0.29015 + 0.0865 (to the bare flange)
    assert 0.637 <= flange_reach.max() <= 0.647 + 1e-6
    assert 0.60 <= flange_reach.max() <= 0.67
    # with the G2 TCP the straight arm reaches 0.27009 + 0.29015 + 0.2466 = 0.80684
    assert 0.78 <= tcp_reach.max() <= 0.80684 + 1e-6
    # the straight-arm configuration is inside the limits (q3 = 3*pi/2 - theta0_3, q5 = 0)
    q3 = 1.5 * math.pi - mk.DH[2][3]
    assert lo[2] < q3 < hi[2]
    pin.framesForwardKinematics(model, data, arm_q(model, [0, -1.0, q3, 0, 0, 0]))
    straight = np.linalg.norm(frame(model, data, "tcp").translation - frame(model, data, "link2").translation)
    assert straight == pytest.approx(0.80684, abs=1e-6)


# ----------------------------------------------------------------------------- home and workspace
def test_home_q(mk, arm):
    model, data = arm
    q6 = np.array(mk.HOME_Q)
    assert q6.shape == (6,)
    lo, hi = model.lowerPositionLimit[:6], model.upperPositionLimit[:6]
    assert np.all(q6 - lo >= 0.1) and np.all(hi - q6 >= 0.1)
    pin.framesForwardKinematics(model, data, arm_q(model, q6))
    tcp = frame(model, data, "tcp")
    assert np.linalg.norm(tcp.translation - [0.28, 0.0, 0.12]) < 1e-3
    assert rot_err(tcp.rotation, TOP_DOWN) < 1e-3
    assert np.allclose(np.array(mk.HOME_TCP_ROT), TOP_DOWN)
    # the script's numpy DH FK agrees
    T = mk.fk_numpy(q6)[-1]
    assert np.linalg.norm(T[:3, 3] - [0.28, 0.0, 0.12]) < 1e-3


@pytest.mark.parametrize("x", [0.20, 0.28, 0.36])
def test_top_down_reach_at_table_height(mk, arm, x):
    model, data = arm
    fid = model.getFrameId("tcp")
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    rng = np.random.default_rng(5)
    failed = []
    for y in (-0.1, 0.0, 0.1):
        target = pin.SE3(TOP_DOWN, np.array([x, y, 0.02]))
        ok = False
        for k in range(6):  # warm start from home first (same wrist branch), then random seeds
            q0 = arm_q(model, mk.HOME_Q) if k == 0 else lo + (hi - lo) * rng.random(model.nq)
            q, err = mk.dls_ik(model, data, fid, target, q0)
            if err < 1e-6 and np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12):
                ok = True
                break
        if not ok:
            failed.append((x, y))
    assert not failed, f"top-down IK failed at {failed}"
