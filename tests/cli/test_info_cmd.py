"""``dogm info``: what a dataroot holds, and its errors in one line."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from tests.fixtures.worlds import REAL_VERSION, SYNTH_VERSION

runner = CliRunner()


def test_info_cli_real(real_dataroot: Path) -> None:
    result = runner.invoke(app, ["info", str(real_dataroot), "--version", REAL_VERSION, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["keyframes"] == 41
    assert report["scenes"][0]["lidar_files_missing"] == report["lidar_records"] - 41
    assert report["annotations"]["vehicle.car"] > 100


def test_info_cli_bad_version_one_line(real_dataroot: Path) -> None:
    result = runner.invoke(app, ["info", str(real_dataroot), "--version", "v1.0-nope"])
    assert result.exit_code == 1
    assert "version 'v1.0-nope' not found" in result.output
    assert "Traceback" not in result.output


def test_info_cli_verbose_shows_traceback(tmp_path: Path) -> None:
    result = runner.invoke(app, ["--verbose", "info", str(tmp_path / "nope")])
    assert result.exit_code == 1
    assert "Traceback" in result.output


def test_info_synthetic_json(synth_dataroot: Path) -> None:
    result = runner.invoke(app, ["info", str(synth_dataroot), "--version", SYNTH_VERSION, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    [scene] = report["scenes"]
    assert scene["keyframes"] == report["keyframes"] == 13  # 6 s at 2 Hz
    assert scene["lidar_files_missing"] == 0 and report["lidar_files_present"] > 100
    assert report["annotations"]["vehicle.car"] > 0
