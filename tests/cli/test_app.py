"""The ``dogm`` app: every command is registered and documented, errors are one line, and the
demo runs every stage end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from cli.app import app

runner = CliRunner()


def _commands() -> list[list[str]]:
    """Every command path of the app, e.g. ["preprocess"], ["bench", "filter"]."""
    root = typer.main.get_command(app)
    paths = []
    for name, command in getattr(root, "commands", {}).items():
        subcommands = getattr(command, "commands", None)
        if subcommands is not None:
            paths += [[name, sub] for sub in subcommands]
        else:
            paths.append([name])
    return paths


def test_the_commands_of_the_readme_are_registered() -> None:
    names = {" ".join(p) for p in _commands()}
    expected = {"synth", "info", "filter", "eval-filter", "preprocess", "validate", "regen-flow"}
    expected |= {"train", "evaluate", "ablation", "render", "demo"}
    expected |= {"bench synth", "bench filter", "bench loader", "bench train", "bench lss"}
    expected |= {"lss train", "lss evaluate"}
    assert expected <= names, expected - names


@pytest.mark.parametrize("path", _commands(), ids=lambda p: " ".join(p))
def test_every_command_has_help(path: list[str]) -> None:
    result = runner.invoke(app, [*path, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage:" in result.output and "--help" in result.output


def test_a_user_error_is_one_line_without_traceback(tmp_path: Path) -> None:
    result = runner.invoke(app, ["validate", str(tmp_path / "nothing.zarr"), "--json"])
    assert result.exit_code == 1
    result = runner.invoke(app, ["evaluate", "copy-present", str(tmp_path / "nothing.zarr")])
    assert result.exit_code == 1
    assert result.output.startswith("error:") and "does not exist" in result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) <= 2


def test_demo_runs_every_stage(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    args = ["demo", "--out", str(out), "--scenes", "1", "--seconds", "3", "--steps", "2"]
    args += ["--camera-steps", "2"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    for path in ("world", "dogm", "run-lss", "store.zarr", "run-tiny", "evaluation.json"):
        assert (out / path).exists(), path
    assert "demo done" in result.output
    # trained on train, evaluated and drawn on the held-out val scene
    evaluation = json.loads((out / "evaluation.json").read_text())
    assert evaluation["split"] == "val" and evaluation["metrics"]["num_windows"] > 0
    assert (out / "report" / "index.html").is_file()
    assert sorted(p.name for p in (out / "render").glob("*.png")) == [
        "synth-val-0002_w000.png",
        "synth-val-0002_w000_run-tiny.png",
    ]
    assert str(out / "report" / "index.html") in result.output.replace("\n", "")
