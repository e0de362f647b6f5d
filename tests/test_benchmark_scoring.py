"""The language scoring the benchmarks share: which cube an evaluation's episodes went for."""

import json
from pathlib import Path

import pytest

from conftest import load_script

REPO = Path(__file__).resolve().parents[1]


def test_instruction_scores_count_the_named_cube_only_when_nearest(tmp_path, monkeypatch):
    setup = load_script(REPO / "benchmarks" / "benchmark_setup.py", monkeypatch)
    # closest approaches in metres, the named cube first
    episodes = [[0.01, 0.20], [0.02, 0.015], [0.10, 0.30], [0.05, 0.01]]
    results = tmp_path / "eval.json"
    results.write_text(json.dumps({"per_episode": [{"closest_approach": a} for a in episodes]}))
    scores = setup.instruction_scores(results)
    # within 3 cm and nearer than the other: only the first (the second is nearer the other cube)
    assert scores["reached_named_cube"] == pytest.approx(1 / 4)
    assert scores["named_cube_nearer"] == pytest.approx(2 / 4)
    assert scores["median_closest_approach_m"] == {"named_cube": pytest.approx(0.035), "other_cube": pytest.approx(0.1075)}
    # A benchmark's language row: the eval summary's success is what "follows the instruction" means.
    row = setup.instruction_result({"success_rate": 0.25, "ci95": [0.05, 0.7], "episodes": 4, "results_file": str(results)})
    assert (row["follows_instruction"], row["ci95"], row["episodes"], row["results_file"]) == (0.25, [0.05, 0.7], 4, str(results))
    assert row["named_cube_nearer"] == scores["named_cube_nearer"] and row["reached_named_cube"] == scores["reached_named_cube"]
