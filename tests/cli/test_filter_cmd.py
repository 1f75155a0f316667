"""run_scene on records and the three commands end to end on a synthetic world."""

from __future__ import annotations

import json
import math
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.app import app
from dogm_pipeline.filter import FilterConfig, FilterError, run_scene
from dogm_pipeline.sensors.records import Keyframe, LidarSweep, SceneRecord
from tests.fixtures.worlds import SYNTH_VERSION


def _sweeps(n: int, dt_us: int, key_every: int) -> tuple[LidarSweep, ...]:
    out = []
    for i in range(n):
        wfe = np.eye(4)
        wfe[:2, 3] = [500.0 + 0.5 * i, 200.0]
        efl = np.eye(4)
        efl[:3, 3] = [0.94, 0.0, 1.84]
        out.append(
            LidarSweep(
                token=f"sd{i}",
                timestamp_us=1_000_000 + i * dt_us,
                is_key_frame=i % key_every == 0,
                sample_token=f"s{i // key_every}",
                path=Path(f"/nonexistent/{i}.bin"),
                world_from_ego=wfe,
                ego_from_lidar=efl,
            )
        )
    return tuple(out)


def _points(sweep: LidarSweep) -> np.ndarray:
    az = np.radians(np.arange(0, 360, 0.3))
    ground = np.concatenate(
        [
            np.stack([r * np.cos(az), r * np.sin(az), np.full_like(az, -1.84)], 1)
            for r in (4, 6, 9, 14)
        ]
    )
    wall_y = np.linspace(-3, 3, 600)
    wall = np.stack([np.full(600, 8.0), wall_y, np.full(600, -1.0)], 1)
    return np.concatenate([ground, wall]).astype(np.float32)


def test_run_scene_one_frame_per_keyframe_and_progress():
    sweeps = _sweeps(12, 50_000, 4)
    kfs = tuple(
        Keyframe(sample_token=s.sample_token, timestamp_us=s.timestamp_us, lidar=s, boxes=())
        for s in sweeps
        if s.is_key_frame
    )
    scene = SceneRecord(
        name="fake", token="t", log_location="x", keyframes=kfs, lidar=sweeps, lidar_rate="sweeps"
    )
    calls = []
    frames = run_scene(
        scene, FilterConfig.small(), load_points=_points, on_sweep=lambda i, n: calls.append((i, n))
    )
    assert [f.timestamp_us for f in frames] == [k.timestamp_us for k in kfs]
    assert [f.sample_token for f in frames] == [k.sample_token for k in kfs]
    assert calls[-1] == (11, 12) and len(calls) == 12
    for f in frames:
        np.testing.assert_allclose(f.states.sum(0), 1.0, atol=1e-5)
        # the grid follows the ego: its centre is within one cell of the ego
        ego_x = 500.0 + 0.5 * int(f.sample_token[1:]) * 4
        assert 0 <= ego_x - f.grid_pose.x_m < f.grid.resolution_m + 1e-9
    # the wall 8 m ahead of the LiDAR is occupied in the last frame
    last = frames[-1]
    half = 0.5 * last.grid.length_m
    wx = 500.0 + 0.5 * 8 + 0.94 + 8.0
    r = int((half - (wx - last.grid_pose.x_m)) / last.grid.resolution_m)
    c = int((half - (200.0 - last.grid_pose.y_m)) / last.grid.resolution_m)
    assert (last.states[1] + last.states[2])[r - 1 : r + 2, c].max() > 0.5


def test_run_scene_rejects_unordered_timestamps():
    sweeps = _sweeps(3, 50_000, 1)
    scene = SceneRecord(
        name="bad",
        token="t",
        log_location="x",
        keyframes=(),
        lidar=(sweeps[1], sweeps[0]),
        lidar_rate="sweeps",
    )
    with pytest.raises(FilterError, match="strictly increasing"):
        run_scene(scene, FilterConfig.small(), load_points=_points)


#: a coarse config that keeps the end-to-end commands fast
TINY = {"resolution_m": 0.4, "size_cells": 200, "num_persistent": 40_000, "num_birth": 4_000,
        "sensor": {"range_resolution_m": 0.2, "azimuth_resolution_deg": 0.5}}  # fmt: skip


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("filter_cfg") / "tiny.json"
    path.write_text(json.dumps(TINY))
    return path


@pytest.fixture(scope="module")
def scene_name(synth_dataroot: Path) -> str:
    return json.loads((synth_dataroot / SYNTH_VERSION / "scene.json").read_text())[0]["name"]


def test_filter_command_writes_grids_and_pictures(
    synth_dataroot, scene_name, tmp_path, tiny_config
):
    runner = CliRunner()
    res = runner.invoke(app, ["filter", str(synth_dataroot), "--version", SYNTH_VERSION, "--scene", scene_name,
                              "--out", str(tmp_path), "--config", str(tiny_config)])  # fmt: skip
    assert res.exit_code == 0, res.output
    npz = sorted(tmp_path.glob("*.npz"))
    assert len(npz) >= 10  # 6 s at 2 Hz keyframes
    d = np.load(npz[-1])
    assert d["states"].shape == (4, 200, 200) and d["velocity"].shape == (2, 200, 200)
    assert json.loads(str(d["config_json"]))["resolution_m"] == 0.4
    np.testing.assert_allclose(d["states"].sum(0), 1.0, atol=1e-5)
    import cv2

    img = cv2.imread(str(npz[-1]).replace(".npz", "_states.png"))
    assert img.shape == (200, 200, 3) and img.max() > 0
    assert cv2.imread(str(npz[-1]).replace(".npz", "_velocity.png")).shape == (200, 200, 3)


def test_filter_command_reports_bad_scene(synth_dataroot, tmp_path):
    res = CliRunner().invoke(
        app,
        [
            "filter",
            str(synth_dataroot),
            "--version",
            SYNTH_VERSION,
            "--scene",
            "nope",
            "--out",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 1 and "nope" in res.output


def test_eval_filter_json_on_synthetic(synth_dataroot, tiny_config):
    res = CliRunner().invoke(app, ["eval-filter", str(synth_dataroot), "--version", SYNTH_VERSION, "--json",
                                   "--config", str(tiny_config)])  # fmt: skip
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output.strip().splitlines()[-1])
    for key in ("dynamic_detection_rate", "velocity_error_median_mps", "parked_false_dynamic_rate",
                "static_false_dynamic_rate", "occupied_agreement", "free_agreement"):  # fmt: skip
        assert key in rep
    assert rep["truth"] == "synthetic_truth" and rep["keyframes"] >= 10
    # the figures say where they were made (they can move with the machine and packages)
    assert rep["environment"]["packages"]["numba"] == version("numba")
    for key in (
        "parked_false_dynamic_rate",
        "static_false_dynamic_rate",
        "occupied_agreement",
        "free_agreement",
    ):
        assert math.isnan(rep[key]) or 0.0 <= rep[key] <= 1.0
    assert rep["free_agreement"] > 0.9


def test_bench_filter_json_small():
    res = CliRunner().invoke(
        app, ["bench", "filter", "--json", "--small", "--seconds", "1.0", "--warmup", "2"]
    )
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output.strip().splitlines()[-1])
    for key in ("median_ms", "p90_ms", "particles", "cells", "floor_ms", "stages"):
        assert key in rep
    assert rep["particles"] == 220_000 and rep["cells"] == 160_000
    assert set(rep["stages"]) == {
        "sensor_model",
        "predict",
        "sort",
        "update",
        "birth",
        "refute",
        "moments",
        "resample",
    }
    assert rep["median_ms"] > 0 and rep["floor_ms"] > 0
    assert rep["environment"]["cpu"]
    out = rep["keyframe_output"]
    assert out["velocity_fusion"] == "rigid" and 0 < out["median_ms"] <= out["p90_ms"]


@pytest.mark.real
def test_eval_filter_on_the_real_scene(real_dataroot, tiny_config):
    res = CliRunner().invoke(app, ["eval-filter", str(real_dataroot), "--version", "v1.0-extract", "--json",
                                   "--config", str(tiny_config)])  # fmt: skip
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output.strip().splitlines()[-1])
    assert (
        rep["truth"] == "annotations"
        and rep["lidar_rate"] == "keyframes"
        and rep["keyframes"] == 41
    )
    assert rep["occupied_agreement"] is None and rep["moving_vehicle_keyframes"] > 0
    assert 0.0 <= rep["static_false_dynamic_rate"] <= 1.0


LIDAR_STATS_KEYS = (
    "beams_missing_fraction",
    "missing_run_beams",
    "below_ground_fraction",
    "below_ground_range_m_q50",
    "below_ground_depth_m_q50",
    "ground_spread_m",
    "obstacle_depth_jump_fraction",
    "measured_consistency",
    "occupied_area_m2",
)


def test_lidar_stats_json_on_synthetic(synth_dataroot):
    res = CliRunner().invoke(app, ["lidar-stats", str(synth_dataroot), "--version", SYNTH_VERSION, "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output.strip().splitlines()[-1])
    (row,) = rep.values()
    assert row["keyframes"] == 13 and all(key in row for key in LIDAR_STATS_KEYS)
    assert 0.0 < row["beams_missing_fraction"] < 0.05 and 0.3 < row["measured_consistency"] <= 1
    q = [row[f"below_ground_range_m_q{p}"] for p in (10, 50, 90)]
    assert q == sorted(q) and q[0] > 0.0


@pytest.mark.real
def test_lidar_stats_on_the_real_scene_finds_its_far_below_ground_returns(real_dataroot):
    """The figures the synthetic realism defaults were set from (docs/synthetic.md)."""
    res = CliRunner().invoke(app, ["lidar-stats", str(real_dataroot), "--version", "v1.0-extract", "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    (row,) = json.loads(res.output.strip().splitlines()[-1]).values()
    assert row["keyframes"] == 41
    assert 0.03 < row["beams_missing_fraction"] < 0.08 and 2.0 < row["missing_run_beams"] < 4.0
    assert 0.01 < row["below_ground_fraction"] < 0.03 and row["below_ground_range_m_q50"] > 30.0
