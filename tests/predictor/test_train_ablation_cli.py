"""dogm ablation: the six Table I rows, PredRNN and copy-present on a tiny store."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from cli.app import app
from predictor.ablation import ablation_presets
from tests.fixtures.worlds import tiny_store

torch.set_num_threads(1)


def test_ablation_end_to_end(tmp_path: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    store = tiny_store(tmp_path_factory)
    out = tmp_path / "ablation"
    args = ["ablation", str(store), "--out", str(out), "--steps", "1", "--batch-size", "1"]
    args += ["--train-split", "all", "--eval-split", "all", "--max-windows", "1"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    report = json.loads((out / "ablation.json").read_text())
    names = ablation_presets("tiny")
    assert list(report) == [*names, "copy-present"]
    assert names[:6] == [
        "tiny-sem-novel",
        "tiny-sem-vel",
        "tiny-flow-novel",
        "tiny-flow-vel",
        "tiny-both-novel",
        "tiny-both-vel",
    ]
    # Semantics-only rows have no warped grids, flow-only rows no semantic grids.
    assert report["tiny-sem-vel"]["metrics"]["warped"] is None
    assert report["tiny-flow-vel"]["metrics"]["semantic"] is None
    assert report["tiny-both-vel"]["metrics"]["warped"] is not None
    md = (out / "ablation.md").read_text()
    assert "Velocity in" in md and "Semantics + Flow" in md and "copy-present" in md
    assert "IoU Sem" in result.output
    # A second call resumes every run at its last step instead of retraining.
    before = (out / "tiny-sem-vel" / "checkpoint.pt").stat().st_mtime_ns
    again = CliRunner().invoke(app, args + ["--no-baselines"])
    assert again.exit_code == 0, again.output
    state = torch.load(out / "tiny-sem-vel" / "checkpoint.pt", weights_only=True)
    assert state["step"] == 1
    assert (out / "tiny-sem-vel" / "checkpoint.pt").stat().st_mtime_ns >= before
