"""The deployable Policy (checks, de-normalization, execution modes) and closed-loop evaluation."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from uniact_adapt.errors import UniactError
from uniact_adapt.evaluation import evaluate, wilson_interval
from uniact_adapt.policy import Policy
from uniact_adapt.scaffold import new_robot
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt.workspace import load_workspace


@pytest.fixture()
def trained(demo_dataset, random_extractor, tmp_path):
    """A head of the official layout (primary camera, no proprio, 4-step chunks, re-planned), whose
    outputs these tests recompute by hand."""
    workspace = load_workspace(new_robot("airbot", mlp_recipe="paper", out=tmp_path / "airbot"))
    train_head(workspace, demo_dataset, tmp_path / "heads", random_extractor, TrainConfig(steps=20, batch_size=8), progress=False)
    return workspace, tmp_path / "heads"


def observation(workspace, seed=0):
    rng = np.random.default_rng(seed)
    images = {c.name: rng.integers(0, 255, (c.height, c.width, 3), dtype=np.uint8) for c in workspace.robot.cameras}
    return {"images": images, "proprio": np.zeros(7), "instruction": "stack the small cube on the cuboid"}


def test_policy_returns_denormalized_first_action(trained):
    workspace, heads = trained
    policy = Policy.load(workspace, heads)
    obs = observation(workspace)
    chunk = policy.predict_chunk(obs)
    assert chunk.shape == (4, 7) and policy.execution == "replan"
    scale = np.asarray(policy.metadata.normalization.action["scale"])
    offset = np.asarray(policy.metadata.normalization.action["offset"])
    with torch.no_grad():
        primary = torch.as_tensor(obs["images"]["primary"]).permute(2, 0, 1)[None]
        u = policy.extractor(primary, [obs["instruction"]], mode="hard").u
        tokens = policy.extractor.encode_views(primary[None]).tokens.mean(dim=2, keepdim=True)
        raw = policy.head(tokens, u).actions[0].double().numpy()
    np.testing.assert_allclose(chunk, raw * scale + offset, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(policy.act(obs), chunk[0], rtol=1e-5, atol=1e-6)
    assert len(policy.latencies_ms) == 1


def test_head_for_another_interface_or_extractor_is_refused(trained, tmp_path):
    workspace, heads = trained
    other = load_workspace(new_robot("airbot", interface="rel_eef", out=tmp_path / "rel"))
    with pytest.raises(UniactError, match="trained for robot 'airbot' with interface 'abs_joint'.*interface 'rel_eef'"):
        Policy.load(other, heads)
    meta_path = heads / "airbot_abs_joint.json"
    meta = json.loads(meta_path.read_text())
    meta["extractor"]["weights_sha256"] = "0" * 64
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(UniactError, match="was trained on extractor uniact-mini-random \\(000000000000\\)"):
        Policy.load(workspace, heads)


def test_missing_camera_in_observation_is_refused(trained):
    workspace, heads = trained
    policy = Policy.load(workspace, heads)
    obs = observation(workspace)
    del obs["images"]["primary"]
    with pytest.raises(UniactError, match="no image from camera\\(s\\) primary"):
        policy.act(obs)


def scripted_chunks(policy, chunks):
    """Make predict_chunk return the given chunks in turn, counting calls."""
    calls = []

    def predict(observation, code=None):
        calls.append(len(calls))
        return chunks[len(calls) - 1]

    policy.predict_chunk = predict
    return calls


def test_open_loop_executes_k_actions_per_chunk(trained):
    workspace, heads = trained
    policy = Policy.load(workspace, heads, execution="open_loop", open_loop_steps=2)
    chunks = [np.full((4, 7), float(i)) + np.arange(4)[:, None] * 0.1 for i in range(3)]
    calls = scripted_chunks(policy, chunks)
    actions = [policy.act(observation(workspace))[0] for _ in range(5)]
    np.testing.assert_allclose(actions, [0.0, 0.1, 1.0, 1.1, 2.0])
    assert len(calls) == 3


def test_ensemble_averages_every_chunk_covering_the_step(trained):
    workspace, heads = trained
    policy = Policy.load(workspace, heads, execution="ensemble")
    chunks = [np.full((4, 7), float(i)) for i in range(3)]
    scripted_chunks(policy, chunks)
    first, second, third = (policy.act(observation(workspace))[0] for _ in range(3))
    assert first == 0.0
    weights = np.exp(-0.01 * np.arange(2))
    assert second == pytest.approx(np.average([0.0, 1.0], weights=weights))
    assert third == pytest.approx(np.average([0.0, 1.0, 2.0], weights=np.exp(-0.01 * np.arange(3))))
    policy.reset()
    scripted_chunks(policy, [np.full((4, 7), 9.0)])
    assert policy.act(observation(workspace))[0] == 9.0  # a new episode forgets the old chunks


def test_ensemble_decay_weights_the_older_predictions(trained):
    workspace, heads = trained
    policy = Policy.load(workspace, heads, execution="ensemble", ensemble_decay=2.0)
    assert policy.execution_settings == {"execution": "ensemble", "ensemble_decay": 2.0}
    scripted_chunks(policy, [np.full((4, 7), float(i)) for i in range(2)])
    policy.act(observation(workspace))
    assert policy.act(observation(workspace))[0] == pytest.approx(1.0 / (1.0 + np.exp(2.0)))  # weights 1 (oldest) and e^-2
    assert Policy.load(workspace, heads, execution="ensemble").ensemble_decay == 0.01  # head.yaml's default, ACT's
    with pytest.raises(UniactError, match="ensemble decay"):
        Policy.load(workspace, heads, execution="ensemble", ensemble_decay=-1.0)


def test_wilson_interval():
    low, high = wilson_interval(40, 50)
    assert low == pytest.approx(0.6696, abs=1e-3) and high == pytest.approx(0.8876, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


def test_evaluate_counts_successes_of_a_replayed_expert(airbot_workspace, tmp_path):
    """evaluate() run on a stand-in policy that replays the scripted expert's actions: every episode
    must succeed, and the results file and video must be written."""
    from uniact_adapt.collect import rollout_expert

    env = airbot_workspace.sim_env(cameras=["primary"])
    seed = airbot_workspace.task.seed
    recorded = [rollout_expert(env, seed + i).action for i in range(2)]
    env.close()

    class ReplayPolicy:
        workspace = airbot_workspace
        metadata = SimpleNamespace(head=airbot_workspace.head)
        execution = "replan"
        execution_settings = {"execution": "replan"}
        latencies_ms = []

        def reset(self):
            self.episode = getattr(self, "episode", -1) + 1
            self.step = 0

        def act(self, observation):
            actions = recorded[self.episode]
            self.step += 1
            return actions[min(self.step - 1, len(actions) - 1)]

    report = evaluate(ReplayPolicy(), episodes=2, videos=1, out=tmp_path / "eval", progress=False)
    assert report.success_rate == 1.0 and report.episodes == 2
    stored = json.loads((tmp_path / "eval" / f"eval-stack_cube-easy-seed{seed}.json").read_text())
    assert [e["success"] for e in stored["per_episode"]] == [True, True]
    assert stored["per_episode"][0]["steps"] <= len(recorded[0])
    # The expert grasps the cube (fingertip centre at its centre) and carries it onto the cuboid,
    # whose centre is under the cube's final place: within a cube's half-size plus the cuboid's.
    for episode in stored["per_episode"]:
        cube, cuboid = episode["closest_approach"]
        assert cube < 0.01 and 0.015 < cuboid < 0.06
    assert (tmp_path / "eval" / "videos" / f"eval-stack_cube-easy-seed{seed}-episode000.mp4").stat().st_size > 1000


def test_without_universal_action_the_head_sees_zeros_and_ignores_the_instruction(demo_dataset, random_extractor, tmp_path):
    workspace = load_workspace(new_robot("airbot", mlp_recipe="paper", out=tmp_path / "airbot"))
    heads = tmp_path / "ablation"
    config = TrainConfig(steps=20, batch_size=8, universal_action=False)
    train_head(workspace, demo_dataset, heads, random_extractor, config, progress=False)
    policy = Policy.load(workspace, heads)
    assert policy.metadata.universal_action is False
    obs = observation(workspace)
    with torch.no_grad():
        primary = torch.as_tensor(obs["images"]["primary"]).permute(2, 0, 1)[None]
        tokens = policy.extractor.encode_views(primary[None]).tokens.mean(dim=2, keepdim=True)
        expected = policy.head(tokens, torch.zeros(1, 128)).actions[0].double().numpy()
    scale = np.asarray(policy.metadata.normalization.action["scale"])
    offset = np.asarray(policy.metadata.normalization.action["offset"])
    np.testing.assert_allclose(policy.predict_chunk(obs), expected * scale + offset, rtol=1e-5, atol=1e-6)
    other = policy.predict_chunk({**obs, "instruction": "put the red cube in the blue tray"})
    np.testing.assert_allclose(other, policy.predict_chunk(obs))


def test_head_yaml_execution_is_the_default_and_a_flag_overrides_it(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    assert airbot_workspace.head.execution == "ensemble"  # the closed-loop MLP recipe of `new-robot`
    train_head(airbot_workspace, demo_dataset, tmp_path / "heads", random_extractor, TrainConfig(steps=5, batch_size=8), progress=False)
    assert Policy.load(airbot_workspace, tmp_path / "heads").execution == "ensemble"
    assert Policy.load(airbot_workspace, tmp_path / "heads", execution="replan").execution == "replan"
