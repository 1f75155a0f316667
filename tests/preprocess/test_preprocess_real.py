"""dogm preprocess on the real scene (keyframes only, gt semantics) and dogm validate on it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.fixtures.cli import run_cli
from tests.fixtures.worlds import REAL_VERSION, small_config_file


@pytest.mark.real
@pytest.mark.slow
def test_preprocess_real_scene_then_validate(real_dataroot: Path, tmp_path: Path) -> None:
    out = tmp_path / "real.zarr"
    result = run_cli(
        "preprocess",
        real_dataroot,
        "--version",
        REAL_VERSION,
        "--out",
        out,
        "--semantics",
        "gt",
        "--lidar-rate",
        "keyframes",
        "--config",
        small_config_file(tmp_path),
        "--json",
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert len(report["written"]) == 1 and not report["failed"]
    check = run_cli("validate", out)
    assert check.exit_code == 0, check.output
    attrs = json.loads((out / "zarr.json").read_text())["attributes"]
    assert attrs["counts"]["windows"] == attrs["scenes"][0]["keyframes"] - 6
    scene = attrs["scenes"][0]["name"]
    scene_attrs = json.loads((out / "scenes" / scene / "zarr.json").read_text())["attributes"]
    assert scene_attrs["lidar_rate"] == "keyframes"
