"""`uniact-adapt codes`: code histograms per (dataset, task) and the JS divergence between them."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from conftest import write_demo_dataset
from typer.testing import CliRunner

from uniact_adapt.universal_actions import js_divergence
from uniact_adapt_cli import model_commands  # noqa: F401  (registers the commands on `app`)
from uniact_adapt_cli.app import app

NAMES = [f"joint{i}" for i in range(1, 7)] + ["gripper"]


def test_js_divergence_is_zero_for_equal_histograms_and_ln2_for_disjoint_ones():
    assert js_divergence([3, 1, 0], [6, 2, 0]) == pytest.approx(0.0, abs=1e-12)
    assert js_divergence([1, 0], [0, 1]) == pytest.approx(math.log(2))
    assert js_divergence([2, 1, 1], [1, 1, 2]) == pytest.approx(js_divergence([1, 1, 2], [2, 1, 1]))


def test_codes_on_two_datasets_gives_a_symmetric_js_matrix_with_a_zero_diagonal(tmp_path):
    one = write_demo_dataset(tmp_path / "one", NAMES, episodes=2, frames=12, seed=1, instructions=("pick up the cube", "push the cube"))
    two = write_demo_dataset(tmp_path / "two", NAMES, episodes=2, frames=12, seed=2, instructions=("pick up the cube",))
    same = shutil.copytree(two, tmp_path / "copy-of-two")
    result = CliRunner().invoke(
        app, ["codes", str(one), str(two), str(same), "--extractor", "uniact-mini-random", "--json", "--out", str(tmp_path / "out")]
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    labels = [g["label"] for g in report["groups"]]
    assert labels == ["one / pick up the cube", "one / push the cube", "two / pick up the cube", "copy-of-two / pick up the cube"]
    assert [g["frames"] for g in report["groups"]] == [12, 12, 24, 24]
    matrix = np.array(report["js_divergence"])
    assert matrix.shape == (4, 4)
    np.testing.assert_allclose(np.diag(matrix), 0.0, atol=1e-12)
    np.testing.assert_allclose(matrix, matrix.T, atol=1e-12)
    assert ((matrix >= 0) & (matrix <= math.log(2) + 1e-12)).all()
    assert matrix[2, 3] == pytest.approx(0.0, abs=1e-12)  # the same frames pick the same codes
    for group in report["groups"]:
        assert sum(report["counts"][group["label"]]) == group["frames"] and 1 <= group["codes_used"] <= group["frames"]
        assert 1.0 <= group["perplexity"] <= group["codes_used"] + 1e-9
    assert (tmp_path / "out" / "codes.json").is_file() and (tmp_path / "out" / "codes-js.png").stat().st_size > 0


def test_codes_refuses_a_dataset_without_the_extractors_camera(tmp_path):
    dataset = write_demo_dataset(tmp_path / "wrist-only", NAMES, cameras=("wrist",), episodes=1, frames=4)
    result = CliRunner().invoke(app, ["codes", str(dataset), "--extractor", "uniact-mini-random"])
    assert result.exit_code != 0
    assert "observation.images.primary" in str(result.exception)
