"""Control interfaces: exact round trips (relabel → execute) and the safety envelope."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import template_kinematics

from uniact_adapt.interfaces import InterfaceExecutor, RobotInterface, SafetyEnvelope, interface_names
from uniact_adapt.interfaces.rotations import matrix_to_6d, matrix_to_rotvec, rotvec_to_matrix, sixd_to_matrix

SINGLE_ARM = ["abs_joint", "rel_joint", "abs_eef", "rel_eef"]


def replay(interface, kinematics, actions, q_start):
    executor = InterfaceExecutor(interface, kinematics, q_start)
    commands = [executor.step(a) for a in actions]
    return np.array([c.q for c in commands]), np.array([c.gripper for c in commands]), commands


def test_interface_names_include_bimanual_versions():
    assert interface_names() == SINGLE_ARM + [f"bimanual_{n}" for n in SINGLE_ARM]


@pytest.mark.parametrize("name", SINGLE_ARM)
def test_round_trip_on_airbot_expert_trajectory(airbot, pick_and_place, name):
    q_commanded, gripper, q_start = pick_and_place(airbot)
    interface = RobotInterface(name, airbot.spec)
    actions = interface.relabel(airbot, q_commanded, gripper[:, None], q_start)
    assert actions.shape == (len(q_commanded), interface.action_dim)
    q_replayed, gripper_replayed, commands = replay(interface, airbot, actions, q_start)
    assert np.abs(q_replayed - q_commanded).max() < 1e-3
    tcp_error = [np.linalg.norm(airbot.arms[0].fk(a)[0] - airbot.arms[0].fk(b)[0]) for a, b in zip(q_replayed, q_commanded)]
    assert max(tcp_error) < 1e-3
    np.testing.assert_allclose(gripper_replayed[:, 0], gripper)
    assert all(c.reachable and not c.clamped for c in commands)


@pytest.mark.parametrize("name", SINGLE_ARM)
def test_bimanual_round_trip_moves_each_arm_independently(airbot_bimanual, pick_and_place, name):
    left_q, left_g, left_start = pick_and_place(airbot_bimanual, 0)
    right_q, right_g, right_start = pick_and_place(airbot_bimanual, 1, shift=(0.02, -0.04))
    steps = min(len(left_q), len(right_q))
    q_commanded = np.hstack([left_q[:steps], right_q[:steps]])
    gripper = np.stack([left_g[:steps], right_g[:steps]], axis=1)
    q_start = np.concatenate([left_start, right_start])
    interface = RobotInterface(f"bimanual_{name}", airbot_bimanual.spec)
    actions = interface.relabel(airbot_bimanual, q_commanded, gripper, q_start)
    assert interface.action_names[0].startswith("left.") and interface.action_names[-1] == "right.gripper"
    q_replayed, gripper_replayed, _ = replay(interface, airbot_bimanual, actions, q_start)
    assert np.abs(q_replayed - q_commanded).max() < 1e-3
    np.testing.assert_allclose(gripper_replayed, gripper)


def test_action_layouts_name_every_dimension(airbot):
    expected = {
        "abs_joint": [f"joint{i}" for i in range(1, 7)] + ["gripper"],
        "rel_joint": [f"d_joint{i}" for i in range(1, 7)] + ["gripper"],
        "abs_eef": ["x", "y", "z", "r11", "r21", "r31", "r12", "r22", "r32", "gripper"],
        "rel_eef": ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"],
    }
    for name, names in expected.items():
        interface = RobotInterface(name, airbot.spec)
        assert interface.action_names == names and interface.action_dim == len(names)


def test_interface_refuses_wrong_arm_count(airbot, airbot_bimanual):
    with pytest.raises(ValueError, match="2-arm robots"):
        RobotInterface("bimanual_abs_joint", airbot.spec)
    with pytest.raises(ValueError, match="1-arm robots"):
        RobotInterface("abs_joint", airbot_bimanual.spec)
    with pytest.raises(KeyError):
        RobotInterface("abs_jonit", airbot.spec)


def test_relative_actions_accumulate_on_the_clamped_command(airbot):
    """A delta beyond the speed cap is clamped, and the next delta starts from the clamped
    command: the commanded target, never the requested or the measured one."""
    spec = airbot.spec
    interface = RobotInterface("rel_joint", spec)
    home = airbot.arms[0].home
    executor = InterfaceExecutor(interface, airbot, home)
    max_step = np.asarray(spec.arms[0].max_speed) / spec.control_rate_hz
    big = np.zeros(7)
    big[0] = 1.0  # rad in one tick: far above 3.14 rad/s at 20 Hz
    first = executor.step(big)
    assert first.clamped and first.q[0] == pytest.approx(home[0] + max_step[0])
    small = np.zeros(7)
    small[0] = 0.01
    second = executor.step(small)
    assert not second.clamped and second.q[0] == pytest.approx(home[0] + max_step[0] + 0.01)


def test_safety_envelope_clamps_step_then_limits(airbot):
    envelope = SafetyEnvelope(airbot.spec)
    upper = np.asarray(airbot.spec.arms[0].upper)
    previous = upper - 0.01
    clamped = envelope.clamp(upper + 1.0, previous)
    np.testing.assert_allclose(clamped, upper)  # step allowed (0.157 rad > 0.01) but the limit holds
    far = envelope.clamp(previous - 1.0, previous)
    np.testing.assert_allclose(previous - far, envelope.max_step)
    assert envelope.violations(upper + 1.0, previous).all()


def test_abs_eef_out_of_reach_is_reported_and_stays_within_envelope(airbot):
    interface = RobotInterface("abs_eef", airbot.spec)
    home = airbot.arms[0].home
    executor = InterfaceExecutor(interface, airbot, home)
    action = np.concatenate([[2.0, 0.0, 0.5], matrix_to_6d(np.eye(3)), [1.0]])
    command = executor.step(action)
    assert not command.reachable
    assert np.all(np.abs(command.q - home) <= executor.envelope.max_step + 1e-12)


@pytest.mark.parametrize("robot", ["panda", "kuka_iiwa"])
def test_small_eef_steps_of_a_redundant_arm_are_reached_and_reported_reachable(robot):
    # 7-DoF arms take IK's null-space term; it must not keep the solver from converging.
    kinematics = template_kinematics(robot)
    home = np.asarray(kinematics.spec.arms[0].home)
    executor = InterfaceExecutor(RobotInterface("rel_eef", kinematics.spec), kinematics, home)
    step = np.array([0.004, -0.005, -0.004, 0.01, 0.0, 0.01, 1.0])
    commands = [executor.step(step) for _ in range(40)]
    assert all(c.reachable for c in commands)
    position, _ = kinematics.arms[0].fk(executor.q_commanded)
    np.testing.assert_allclose(position - kinematics.arms[0].fk(home)[0], 40 * step[:3], atol=1e-4)


def test_action_of_wrong_size_is_refused(airbot):
    executor = InterfaceExecutor(RobotInterface("abs_joint", airbot.spec), airbot, airbot.arms[0].home)
    with pytest.raises(ValueError, match="expects \\(7,\\)"):
        executor.step(np.zeros(6))


def test_rotation_representations_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        rotation = rotvec_to_matrix(rng.normal(size=3))
        np.testing.assert_allclose(sixd_to_matrix(matrix_to_6d(rotation)), rotation, atol=1e-12)
        np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(rotation)), rotation, atol=1e-12)
    # Any 6 numbers decode to a proper rotation (what a network outputs is never exact).
    decoded = sixd_to_matrix(rng.normal(size=6))
    np.testing.assert_allclose(decoded.T @ decoded, np.eye(3), atol=1e-12)
    assert np.linalg.det(decoded) == pytest.approx(1.0)
