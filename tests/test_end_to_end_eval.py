"""A trained head driven end to end: train → Policy.load → evaluate() and the `eval` command, in
PyBullet, on a tiny workspace (the uniact-mini-random extractor, a few training steps, 2 short episodes)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from uniact_adapt.evaluation import evaluate
from uniact_adapt.policy import Policy
from uniact_adapt.scaffold import new_robot
from uniact_adapt.sim.env import SimEnv
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt.workspace import TASK_FILE, load_workspace
from uniact_adapt_cli.main import app

EPISODES = 2
TASK_MAX_STEPS = 4  # task.yaml's, which the `eval` command uses
CALL_MAX_STEPS = 3  # evaluate()'s argument, which overrides task.yaml


@pytest.fixture(scope="module")
def trained(tmp_path_factory, demo_dataset, random_extractor):
    """An AIRBOT workspace whose task.yaml allows TASK_MAX_STEPS steps, and a head trained 5 steps."""
    root = tmp_path_factory.mktemp("end_to_end")
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("UNIACT_ADAPT_CACHE", str(root / "feature-cache"))  # never the user's cache
        folder = new_robot("airbot", out=root / "airbot")
        task = yaml.safe_load((folder / TASK_FILE).read_text())
        (folder / TASK_FILE).write_text(yaml.safe_dump({**task, "max_steps": TASK_MAX_STEPS}))
        workspace = load_workspace(folder)
        assert workspace.robot.interface == "abs_joint"  # check_results reads the actions as joint targets
        train_head(workspace, demo_dataset, root / "heads", random_extractor, TrainConfig(steps=5, batch_size=8), progress=False)
    return workspace, root / "heads"


@pytest.fixture()
def executed(monkeypatch) -> list:
    """(action, joint command the simulated robot was sent) of every control step, in order."""
    steps = []
    original = SimEnv.step

    def step(self, action):
        result = original(self, action)
        steps.append((np.array(action, dtype=float), result.command))
        return result

    monkeypatch.setattr(SimEnv, "step", step)
    return steps


def check_results(workspace, results_file: Path, max_steps: int, executed: list) -> dict:
    """The results file's claims hold together and every executed command was inside the joint limits."""
    stored = json.loads(results_file.read_text())
    episodes = stored["per_episode"]
    assert len(episodes) == stored["episodes"] == EPISODES
    assert [e["seed"] for e in episodes] == [workspace.task.seed + i for i in range(EPISODES)]
    assert stored["success_rate"] == sum(e["success"] for e in episodes) / EPISODES
    for episode in episodes:
        # A failed episode runs out its steps; a successful one stops at the step it succeeds.
        assert 1 <= episode["steps"] <= max_steps and (episode["success"] or episode["steps"] == max_steps)
    assert len(executed) == sum(e["steps"] for e in episodes)  # one command per control step, none after the end
    lower = np.concatenate([arm.lower for arm in workspace.robot.arms])
    upper = np.concatenate([arm.upper for arm in workspace.robot.arms])
    asked = np.stack([action[: len(lower)] for action, _ in executed])  # abs_joint: the joint targets themselves
    assert ((asked < lower) | (asked > upper)).any(), "the head never asked for a target outside the limits: nothing checked"
    q = np.stack([command.q for _, command in executed])
    assert np.isfinite(q).all() and (q >= lower).all() and (q <= upper).all()
    grippers = np.stack([command.gripper for _, command in executed])
    assert ((grippers >= 0.0) & (grippers <= 1.0)).all()
    return stored


def test_evaluate_a_trained_policy(trained, executed, tmp_path):
    workspace, heads = trained
    policy = Policy.load(workspace, heads)
    report = evaluate(policy, episodes=EPISODES, max_steps=CALL_MAX_STEPS, out=tmp_path / "eval", progress=False)
    assert len(report.per_episode) == report.episodes == EPISODES
    assert report.success_rate == sum(e.success for e in report.per_episode) / EPISODES
    results_file = Path(report.results_file)
    assert results_file.parent == tmp_path / "eval"
    stored = check_results(workspace, results_file, CALL_MAX_STEPS, executed)
    assert stored["success_rate"] == report.success_rate
    assert len(policy.latencies_ms) > 0 and report.latency_ms > 0


def test_eval_command_on_a_trained_head(trained, executed, tmp_path):
    workspace, heads = trained
    result = CliRunner().invoke(
        app, ["eval", str(workspace.root), "--head", str(heads), "--episodes", str(EPISODES), "--out", str(tmp_path / "cli"), "--json"]
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["episodes"] == EPISODES and 0.0 <= summary["ci95"][0] <= summary["success_rate"] <= summary["ci95"][1] <= 1.0
    results_file = Path(summary["results_file"])
    assert results_file.parent == tmp_path / "cli"
    stored = check_results(workspace, results_file, TASK_MAX_STEPS, executed)
    assert stored["success_rate"] == summary["success_rate"]


def test_episodes_in_parallel_processes_give_the_results_of_one(trained, tmp_path):
    """`workers`: each process runs its own simulator and policy copy; every episode's outcome,
    step counts and closest approaches match a serial run's, in seed order, videos included."""
    workspace, heads = trained
    serial = evaluate(Policy.load(workspace, heads), episodes=3, max_steps=12, videos=1, out=tmp_path / "serial", progress=False)
    parallel = evaluate(
        Policy.load(workspace, heads), episodes=3, max_steps=12, videos=1, out=tmp_path / "parallel", progress=False, workers=2
    )
    assert [asdict(r) for r in parallel.per_episode] == [asdict(r) for r in serial.per_episode]
    assert [r.seed for r in parallel.per_episode] == [workspace.task.seed + i for i in range(3)]
    assert len(parallel.videos) == 1 and Path(parallel.videos[0]).stat().st_size > 0
    assert parallel.latency_ms > 0
    result = CliRunner().invoke(
        app,
        ["eval", str(workspace.root), "--head", str(heads), "--episodes", "2", "--workers", "2", "--out", str(tmp_path / "cli"), "--json"],
    )
    assert result.exit_code == 0, result.output
    stored = json.loads(Path(json.loads(result.stdout)["results_file"]).read_text())
    assert [e["seed"] for e in stored["per_episode"]] == [workspace.task.seed, workspace.task.seed + 1]
