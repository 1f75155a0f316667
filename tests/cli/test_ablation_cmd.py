"""dogm ablation: the six Table I rows, PredRNN and copy-present on a tiny store."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from cli.app import app
from predictor.ablation import ablation_presets
from tests.fixtures.training import count_training_steps
from tests.fixtures.worlds import tiny_store

torch.set_num_threads(1)


def test_ablation_end_to_end(
    tmp_path: Path, tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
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
    page = (out / "report" / "index.html").read_text()  # every row in the report
    assert all(name in page for name in [*names, "copy-present"])
    assert "report/index.html" in result.output.replace("\n", "")
    # A second call resumes every run at its last step: the runs that reached the requested
    # steps take no step, and their weights stay those of the first call.
    checkpoint = out / "tiny-sem-vel" / "checkpoint.pt"
    first = torch.load(checkpoint, weights_only=True)
    steps = count_training_steps(monkeypatch)
    again = CliRunner().invoke(app, args + ["--no-baselines", "--no-report"])
    assert again.exit_code == 0, again.output
    assert sum(steps.values()) == 0, steps
    state = torch.load(checkpoint, weights_only=True)
    assert state["step"] == 1
    assert state["model"].keys() == first["model"].keys()
    assert all(torch.equal(state["model"][k], v) for k, v in first["model"].items())
    # One more step asked for: every row continues from its checkpoint with exactly one
    # step (a retrained row would take two).
    more = [*args, "--no-baselines", "--no-report"]
    more[more.index("--steps") + 1] = "2"
    third = CliRunner().invoke(app, more)
    assert third.exit_code == 0, third.output
    assert steps == Counter(dict.fromkeys(names[:6], 1)), steps
    assert torch.load(checkpoint, weights_only=True)["step"] == 2
