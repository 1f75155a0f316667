"""``dogm synth`` and ``dogm bench synth``."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from dogm_pipeline.synthetic import TRUTH_DIR, VERSION


def test_cli_synth_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "world"
    result = CliRunner().invoke(
        app, ["synth", str(out), "--scenes", "1", "--seconds", "1", "--seed", "4",
              "--camera-scale", "0.05"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "synth-0001" in result.output
    assert (out / VERSION / "scene.json").is_file()
    assert (out / TRUTH_DIR / "synth-0001.npz").is_file()
    assert len(list((out / "samples" / "CAM_FRONT").glob("*.jpg"))) == 3


def test_cli_synth_bad_option_is_one_line(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["synth", str(tmp_path), "--camera-scale", "5"])
    assert result.exit_code == 1
    assert "camera_scale" in result.output
    assert "Traceback" not in result.output


def test_cli_synth_out_is_a_file_is_one_line(tmp_path: Path) -> None:
    target = tmp_path / "file.txt"
    target.write_text("not a folder")
    result = CliRunner().invoke(app, ["synth", str(target), "--seconds", "1", "--no-cameras"])
    assert result.exit_code == 1
    assert "not a folder" in result.output and "Traceback" not in result.output


def test_bench_synth_prints_the_scene_statistics() -> None:
    args = ["bench", "synth", "--seconds", "1", "--no-cameras", "--seed", "2"]
    table = CliRunner().invoke(app, args)
    assert table.exit_code == 0, table.output
    assert "LiDAR sweeps" in table.output and "points per sweep" in table.output
    result = CliRunner().invoke(app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["sweeps"] == 21  # 1 s of 20 Hz sweeps, both ends
    assert report["images"] == 0
    assert 0 < report["points_min"] <= report["points_mean"] <= report["points_max"]
    assert report["annotations"] >= report["objects"] > 0
