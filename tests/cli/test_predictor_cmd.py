"""End to end through the CLI: preprocess a tiny store, dogm train (+ resume), dogm
evaluate (a run, copy-present, multimodal), dogm bench train, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from cli.app import app
from tests.fixtures.worlds import tiny_store

torch.set_num_threads(1)
runner = CliRunner()


def _invoke(*args: object):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One 4 s synthetic scene (3 windows), fast filter settings."""
    return tiny_store(tmp_path_factory)


def test_train_resume_evaluate(store: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    common = ("--preset", "tiny", "--out", run, "--split", "all", "--batch-size", "2")
    result = _invoke("train", store, *common, "--steps", "2", "--checkpoint-every", "1")
    assert result.exit_code == 0, result.output
    assert "trained tiny to step 2" in result.output
    assert (run / "checkpoint.pt").is_file() and (run / "run.json").is_file()
    assert list((run / "tensorboard").iterdir())

    result = _invoke("train", store, *common, "--steps", "3")
    assert result.exit_code == 1 and "--resume" in result.output  # one line, no traceback
    result = _invoke("train", store, *common, "--steps", "3", "--resume")
    assert result.exit_code == 0, result.output
    assert "to step 3" in result.output

    out_json = tmp_path / "eval.json"
    result = _invoke("evaluate", run, store, "--split", "all", "--json", "--out", out_json)
    assert result.exit_code == 0, result.output
    report = json.loads(out_json.read_text())
    assert json.loads(result.stdout) == report
    m = report["metrics"]
    assert m["num_windows"] == 3
    assert m["settings"]["two_wheelers_as_vehicles"] is False
    for section in ("present", "semantic", "warped", "epe", "flow_grounded", "retention", "moving"):
        assert m[section] is not None, section
    assert set(m["semantic"]["steps"]) == {"t+1", "t+2", "t+3", "t+4"}

    result = _invoke("evaluate", run, store, "--split", "all", "--samples", "2")
    assert result.exit_code == 0, result.output
    assert "IoU Sem" in result.output and "diversity" in result.output


def test_copy_present_needs_no_training(store: Path) -> None:
    result = _invoke("evaluate", "copy-present", store, "--split", "all")
    assert result.exit_code == 0, result.output
    assert "IoU Sem" in result.output and "copy-present" in result.output
    result = _invoke("evaluate", "copy-present", store, "--split", "all", "--samples", "3")
    assert result.exit_code == 1 and "deterministic" in result.output


def test_predrnn_through_the_same_commands(store: Path, tmp_path: Path) -> None:
    run = tmp_path / "predrnn"
    result = _invoke(
        "train",
        store,
        "--preset",
        "predrnn_tiny",
        "--out",
        run,
        "--split",
        "all",
        "--steps",
        "1",
        "--no-tensorboard",
    )
    assert result.exit_code == 0, result.output
    result = _invoke("evaluate", run, store, "--split", "all", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["metrics"]["semantic"] is not None and report["metrics"]["warped"] is None


def test_one_line_errors(store: Path, tmp_path: Path) -> None:
    result = _invoke("train", store, "--preset", "huge", "--out", tmp_path / "r", "--steps", "1")
    assert result.exit_code == 1 and "unknown preset" in result.output
    result = _invoke("evaluate", tmp_path / "missing", store)
    assert result.exit_code == 1 and "no checkpoint" in result.output
    result = _invoke("evaluate", "copy-present", store, "--split", "nope")
    assert result.exit_code == 1 and "splits" in result.output


def test_bench_train_json() -> None:
    result = _invoke("bench", "train", "--preset", "tiny", "--grid", "32", "--steps", "1", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["preset"] == "tiny" and report["windows_per_s"] > 0
    assert report["peak_rss_mb"] > 0 and report["batch_size"] == 4
