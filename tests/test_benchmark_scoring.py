"""What the benchmarks share: the language scoring (which cube an evaluation's episodes went for), the reuse of finished stages and the privileged MLP's recipe variants."""

import json

import numpy as np
import pytest

from benchmarks.benchmark_setup import instruction_result, instruction_scores, reuse_or_run


def test_instruction_scores_count_the_named_cube_only_when_nearest(tmp_path):
    # closest approaches in metres, the named cube first
    episodes = [[0.01, 0.20], [0.02, 0.015], [0.10, 0.30], [0.05, 0.01]]
    results = tmp_path / "eval.json"
    results.write_text(json.dumps({"per_episode": [{"closest_approach": a} for a in episodes]}))
    scores = instruction_scores(results)
    # within 3 cm and nearer than the other: only the first (the second is nearer the other cube)
    assert scores["reached_named_cube"] == pytest.approx(1 / 4)
    assert scores["named_cube_nearer"] == pytest.approx(2 / 4)
    assert scores["median_closest_approach_m"] == {"named_cube": pytest.approx(0.035), "other_cube": pytest.approx(0.1075)}
    # A benchmark's language row: the eval summary's success is what "follows the instruction" means.
    row = instruction_result({"success_rate": 0.25, "ci95": [0.05, 0.7], "episodes": 4, "results_file": str(results)})
    assert (row["follows_instruction"], row["ci95"], row["episodes"], row["results_file"]) == (0.25, [0.05, 0.7], 4, str(results))
    assert row["named_cube_nearer"] == scores["named_cube_nearer"] and row["reached_named_cube"] == scores["reached_named_cube"]


def test_a_benchmark_reuses_a_run_of_the_same_settings_and_starts_afresh_on_other_ones(tmp_path):
    heads = tmp_path / "heads"
    record = heads / "benchmark-train.json"
    seen = []

    def train(weights: str):
        def run():
            # what a resumed training would find: the state an earlier run left in the folder
            seen.append(sorted(path.name for path in heads.iterdir()) if heads.exists() else [])
            heads.mkdir(exist_ok=True)
            (heads / "state").write_text(weights)
            return {"weights": weights}

        return run

    assert reuse_or_run(record, {"weights": "a"}, train("a"), folder=heads) == {"weights": "a"}
    assert reuse_or_run(record, {"weights": "a"}, train("again"), folder=heads) == {"weights": "a"}  # reused, not rerun
    assert seen == [[]]
    # Weights shipped since: the earlier run's state is gone before the new run starts.
    assert reuse_or_run(record, {"weights": "b"}, train("b"), folder=heads) == {"weights": "b"}
    assert seen == [[], []] and (heads / "state").read_text() == "b"
    assert json.loads(record.read_text())["settings"] == {"weights": "b"}


def test_new_arms_keys_demos_on_what_collect_reads_and_heads_on_everything(tmp_path):
    from benchmarks.new_arms import HEAD_ONLY_FILES, _workspace_digest

    for name, text in {"robot.yaml": "name: arm\n", "head.yaml": "type: mlp\n", "README.md": "# arm\n"}.items():
        (tmp_path / name).write_text(text)
    demos_key, head_key = _workspace_digest(tmp_path, skip=HEAD_ONLY_FILES), _workspace_digest(tmp_path)
    (tmp_path / "head.yaml").write_text("type: act\n")
    assert _workspace_digest(tmp_path, skip=HEAD_ONLY_FILES) == demos_key
    assert _workspace_digest(tmp_path) != head_key
    (tmp_path / "robot.yaml").write_text("name: other\n")
    assert _workspace_digest(tmp_path, skip=HEAD_ONLY_FILES) != demos_key


def test_the_privileged_mlp_predicts_relative_joints_about_the_row_it_is_given():
    """With `relative_joints` the MLP learns actions minus the measured joints and adds the row's
    joints back: on demos whose actions are the measured joints, a row far outside them maps to
    its own joints."""
    from benchmarks.privileged_bc import CHUNK, train_mlp

    rng = np.random.default_rng(0)
    inputs = np.concatenate([rng.normal(size=(256, 3)), rng.uniform(-0.5, 0.5, size=(256, 2))], axis=1)  # 3 object, 2 joints
    chunks = np.repeat(inputs[:, None, 3:], CHUNK, axis=1)  # hold still: the action is the joints in force
    row = np.array([0.3, -0.2, 0.1, 1.5, -1.5])  # joints far outside the demos' range
    relative = train_mlp(inputs, chunks, proprio_dims=2, proprio_noise=0.0, steps=200, relative_joints=2)(row)
    assert relative.shape == (CHUNK, 2) and np.abs(relative - row[3:]).max() < 0.05
