"""Normalization fitted on demos: modes, the gripper mapping and the floors on near-constant dimensions."""

import numpy as np
import pytest

from uniact_adapt.data.normalization import PROPRIO_SCALE_FLOOR, SCALE_FLOOR, Normalizer, fit_normalization
from uniact_adapt.errors import UniactError


def demo_values(rng, frames=500):
    """Joint 0 moves, joint 1 is held still (as AIRBOT's joint 4 is in stack_cube), dim 2 is a gripper."""
    return np.stack([rng.uniform(-1.0, 1.0, frames), np.full(frames, -1.571), rng.uniform(0.0, 1.0, frames)], axis=1)


@pytest.mark.parametrize("mode", ["mean_std", "min_max", "quantile"])
def test_round_trip_and_gripper_mapping(mode):
    values = demo_values(np.random.default_rng(0))
    normalization, floored = fit_normalization(mode, values, [2])
    normalizer = Normalizer(normalization)
    normalized = normalizer.normalize_actions(values)
    np.testing.assert_allclose(normalizer.denormalize_actions(normalized), values, atol=1e-9)
    np.testing.assert_allclose(normalized[:, 2], 2 * values[:, 2] - 1)  # [0, 1] → [-1, 1] in every mode
    assert floored == [1]


def test_held_joint_gets_the_action_floor():
    normalization, _ = fit_normalization("mean_std", demo_values(np.random.default_rng(0)), [2])
    assert normalization.action["scale"][1] == SCALE_FLOOR


def test_measured_jitter_on_a_held_joint_stays_within_a_standard_deviation():
    rng = np.random.default_rng(0)
    values = demo_values(rng)
    normalization, _ = fit_normalization("mean_std", values, [2], proprio=values, proprio_gripper_dims=[2])
    assert normalization.proprio["scale"][1] == PROPRIO_SCALE_FLOOR
    at_run_time = values[:5].copy()
    at_run_time[:, 1] += 0.007  # what contact and tracking did to AIRBOT's held joint in closed loop
    assert np.all(np.abs(Normalizer(normalization).normalize_proprio(at_run_time)[:, 1]) <= 1.0)


def test_unknown_mode_is_refused():
    with pytest.raises(UniactError, match="min_max"):
        fit_normalization("z_score", demo_values(np.random.default_rng(0)), [2])
