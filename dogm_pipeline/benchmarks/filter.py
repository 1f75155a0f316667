"""``dogm bench filter``: cycle time of the filter on a recorded synthetic scene.

The memory-traffic floor is the traffic one cycle must move (``BYTES_PER_PARTICLE`` per
particle slot and ``BYTES_PER_CELL`` per cell, ANCHORS.md) divided by this machine's copy
bandwidth measured with ``np.copyto`` of a large array (bytes read + written per second).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.frames import frame_from_filter
from dogm_pipeline.filter.particle_filter import STAGES, ParticleFilter
from dogm_pipeline.filter.sensor_model import InverseSensorModel
from dogm_pipeline.provenance import environment

BYTES_PER_PARTICLE = 156
BYTES_PER_CELL = 104
REAL_TIME_MS = 50.0


def copy_bandwidth_gbps(nbytes: int = 256 * 2**20, repeats: int = 5) -> float:
    """Best of ``repeats`` np.copyto of an ``nbytes`` array: (read + write) bytes / s / 1e9."""
    src = np.ones(nbytes // 4, np.float32)
    dst = np.empty_like(src)
    np.copyto(dst, src)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.copyto(dst, src)
        best = min(best, time.perf_counter() - t0)
    return 2.0 * src.nbytes / best / 1e9


def bench_filter(
    config: FilterConfig | None = None,
    *,
    duration_s: float = 4.0,
    warmup_cycles: int = 10,
    seed: int = 3,
    on_cycle: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run ``config`` (default: the default FilterConfig) on a synthetic scene written to a
    temp dir; returns median / p90 cycle times (ms), per stage, and the floor.

    ``keyframe_output`` times building the output frame (states, velocity and the output
    velocity fusion) at the keyframes (2 Hz, as the pipeline does); it is not part of the
    cycle total."""
    from dogm_pipeline.sensors.nuscenes_reader import NuScenesReader
    from dogm_pipeline.sensors.points import load_lidar_points
    from dogm_pipeline.synthetic import SynthConfig, write_world

    cfg = config if config is not None else FilterConfig()
    with tempfile.TemporaryDirectory(prefix="dogm_bench_filter_") as tmp:
        root = Path(tmp)
        names = write_world(
            root, SynthConfig(num_scenes=1, duration_s=duration_s, seed=seed, cameras=False)
        )
        reader = NuScenesReader(root, "v1.0-synthetic")
        scene = reader.scene(names[0])
        sweeps = list(scene.lidar)
        clouds = [load_lidar_points(s) for s in sweeps]
    pf = ParticleFilter(cfg)
    ism = InverseSensorModel(cfg)
    rows: list[dict[str, float]] = []
    n = len(sweeps)
    for i, (sweep, pts) in enumerate(zip(sweeps, clouds, strict=True)):
        pf.place_grid(float(sweep.world_from_ego[0, 3]), float(sweep.world_from_ego[1, 3]))
        pose = pf.grid_pose()
        t0 = time.perf_counter()
        z_occ, z_free = ism.measure(
            pts, sweep.world_from_ego, sweep.ego_from_lidar, (pose.x_m, pose.y_m)
        )
        t1 = time.perf_counter()
        pf.step(z_occ, z_free, sweep.timestamp_us, compute_moments=True)
        t2 = time.perf_counter()
        row = dict(pf.timings_ms)
        row["sensor_model"] = (t1 - t0) * 1e3
        row["total"] = (t2 - t0) * 1e3
        if sweep.is_key_frame:  # the output is built at keyframes, as in run_scene
            frame_from_filter(pf, sweep.timestamp_us, sweep.sample_token)
            row["keyframe_output"] = (time.perf_counter() - t2) * 1e3
        rows.append(row)
        if on_cycle is not None:
            on_cycle(i, n)
    timed = rows[warmup_cycles:] if len(rows) > warmup_cycles else rows
    totals = np.array([r["total"] for r in timed])
    stages = {
        s: {
            "median_ms": float(np.median([r[s] for r in timed])),
            "p90_ms": float(np.percentile([r[s] for r in timed], 90)),
        }
        for s in STAGES
    }
    frames_ms = [r["keyframe_output"] for r in timed if "keyframe_output" in r]
    bw = copy_bandwidth_gbps()
    particles = cfg.num_persistent + cfg.num_birth
    floor_ms = (BYTES_PER_PARTICLE * particles + BYTES_PER_CELL * cfg.num_cells) / (bw * 1e9) * 1e3
    median = float(np.median(totals))
    return {
        "environment": environment(),
        "median_ms": median,
        "p90_ms": float(np.percentile(totals, 90)),
        "particles": particles,
        "persistent_particles": cfg.num_persistent,
        "birth_particles": cfg.num_birth,
        "cells": cfg.num_cells,
        "cycles": int(totals.size),
        "warmup_cycles": min(warmup_cycles, len(rows)),
        "realtime_ms": REAL_TIME_MS,
        "ratio_to_realtime": median / REAL_TIME_MS,
        "copy_bandwidth_gbps": bw,
        "floor_ms": floor_ms,
        "ratio_to_floor": median / floor_ms,
        "floor_model": f"{BYTES_PER_PARTICLE} B/particle + {BYTES_PER_CELL} B/cell at the copy bandwidth",
        "stages": stages,
        "keyframe_output": {
            "median_ms": float(np.median(frames_ms)) if frames_ms else None,
            "p90_ms": float(np.percentile(frames_ms, 90)) if frames_ms else None,
            "keyframes": len(frames_ms),
            "velocity_fusion": cfg.velocity_fusion,
        },
    }
