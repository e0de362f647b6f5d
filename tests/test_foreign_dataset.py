"""A LeRobot dataset as another robot stack records it (its own names, order and units: joints in
degrees, the gripper from 0 to 100) trains a head through features.yaml's dimension mapping."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import follower_like_dataset, map_follower_like

from uniact_adapt.config import ConfigError
from uniact_adapt.data.features import DEGREES
from uniact_adapt.errors import UniactError
from uniact_adapt.training.demos import open_demos
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt.workspace import load_workspace

SIZE = 32


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two AIRBOT expert episodes of ours, and the same states and actions written through
    LeRobot's own API in a follower's layout: `<joint>.pos` in degrees in reverse order, then
    `gripper.pos` from 0 (closed) to 100 (open)."""
    return follower_like_dataset(tmp_path_factory.mktemp("foreign"), size=SIZE)


def test_a_dataset_in_its_own_names_order_and_units_trains_a_head(recorded, tmp_path, random_extractor):
    workspace, episodes, theirs, joints = recorded
    mapped = map_follower_like(workspace, joints)
    demos = open_demos(theirs, mapped)
    assert demos.recorded_state_names == [f"{joint}.pos" for joint in reversed(joints)] + ["gripper.pos"]
    np.testing.assert_allclose(demos.actions, np.concatenate([e["action"] for e in episodes]), atol=1e-5)
    np.testing.assert_allclose(demos.proprio, np.concatenate([e["observation.state"] for e in episodes]), atol=1e-5)
    result = train_head(mapped, theirs, tmp_path / "heads", random_extractor, TrainConfig(steps=5, batch_size=8), progress=False)
    assert result.steps == 5 and result.frames == len(demos.actions)


def test_a_joint_left_in_degrees_is_refused_by_the_urdf_limits(recorded):
    workspace, _, theirs, joints = recorded
    with pytest.raises(UniactError, match=r"outside the joint's limits .* \(rad\); check its scale and offset \(degrees to radians"):
        open_demos(theirs, map_follower_like(workspace, joints, joint_scale=1.0))


def test_a_mapping_that_names_a_missing_dimension_or_miscounts_is_refused(recorded):
    workspace, _, theirs, joints = recorded
    wrong_name = [{"name": "shoulder_pan.pos"}] + [{"name": f"{j}.pos", "scale": DEGREES} for j in joints[1:]] + [{"name": "gripper.pos"}]
    with pytest.raises(
        UniactError,
        match=r"action_dimensions\[0\] \(joint1\): the dataset's action 'action' has no dimension 'shoulder_pan.pos'; it has joint6.pos",
    ):
        open_demos(theirs, map_follower_like(workspace, joints, action_dimensions=wrong_name))
    with pytest.raises(UniactError, match=r"state_dimensions has 6 entries; airbot's state has 7: joint1, .*gripper"):
        open_demos(theirs, map_follower_like(workspace, joints, state_dimensions=[{"name": f"{j}.pos"} for j in joints]))
    with pytest.raises(ConfigError, match="not gripper_range"):
        map_follower_like(workspace, joints, gripper_range=[0, 100])


def test_joint_limits_are_checked_per_arm_in_each_layout(tmp_path):
    """A bimanual action holds [arm 0 joints, arm 0 gripper, arm 1 joints, arm 1 gripper]; the state
    holds every arm's joints, then the grippers: each joint is checked against its own limits."""
    from uniact_adapt.scaffold import new_robot
    from uniact_adapt.training.demos import _check_joint_limits

    workspace = load_workspace(new_robot("airbot_bimanual", interface="bimanual_abs_joint", out=tmp_path / "bimanual"))
    interface = workspace.interface()
    arms = workspace.robot.arms
    # Each arm at a posture near joint1's upper limit, which lies outside joint2's range.
    posture = [np.array(arm.home) for arm in arms]
    for q, arm in zip(posture, arms):
        q[0] = arm.upper[0] - 0.01
        assert q[0] > arm.upper[1] + 0.05
    action = np.concatenate([posture[0], [1.0], posture[1], [1.0]])[None]
    state = np.concatenate([posture[0], posture[1], [1.0, 1.0]])[None]
    _check_joint_limits(action, interface, "action", tmp_path, workspace)
    _check_joint_limits(state, interface, "state", tmp_path, workspace)
    action[0, 7] = arms[1].upper[0] + 1.0  # arm 1's first joint, after arm 0's gripper
    with pytest.raises(UniactError, match=rf"action dimension 7 \({arms[1].joints[0]}\)"):
        _check_joint_limits(action, interface, "action", tmp_path, workspace)
