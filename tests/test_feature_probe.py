"""The feature probe's statistics: a feature that holds the grasp pose scores near 1, noise near or below 0."""

import numpy as np

from benchmarks.feature_probe import cross_validated_r2, grasp_poses


def test_r2_tells_an_informative_feature_from_noise():
    rng = np.random.default_rng(0)
    cube_xy = rng.uniform(-1, 1, (100, 2))
    grasp = np.stack([np.arctan2(cube_xy[:, 1], 1.0), 0.5 * cube_xy[:, 0]], axis=1)
    informative = np.concatenate([cube_xy @ rng.normal(size=(2, 64)), rng.normal(0, 0.01, (100, 64))], axis=1)
    noise = rng.normal(size=(100, 128))
    assert cross_validated_r2(informative, grasp, ridge=1.0).min() > 0.95
    assert cross_validated_r2(noise, grasp, ridge=100.0).max() < 0.1


def test_grasp_pose_is_the_command_when_the_gripper_starts_closing():
    actions = np.zeros((6, 3))
    actions[:, 0], actions[:, 1] = np.arange(6), -np.arange(6)
    actions[:, 2] = [1.0, 1.0, 1.0, 0.5, 0.0, 0.0]
    never_closes = actions.copy()
    never_closes[:, 2] = 1.0
    np.testing.assert_array_equal(grasp_poses([actions, never_closes], joints=2), [[3, -3], [5, -5]])
