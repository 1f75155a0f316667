"""bench_filter on a 1 s scene with the small preset: the report's shape and its ratios."""

from __future__ import annotations

import math

from dogm_pipeline.benchmarks.filter import (
    BYTES_PER_CELL,
    BYTES_PER_PARTICLE,
    REAL_TIME_MS,
    bench_filter,
)
from dogm_pipeline.filter import FilterConfig
from dogm_pipeline.filter.particle_filter import STAGES
from dogm_pipeline.synthetic import SynthConfig


def test_bench_filter_report_on_a_short_scene() -> None:
    cfg = FilterConfig.small()
    seen: list[tuple[int, int]] = []
    rep = bench_filter(
        cfg, duration_s=1.0, warmup_cycles=2, on_cycle=lambda i, n: seen.append((i, n))
    )
    sweeps = SynthConfig(duration_s=1.0).num_sweeps
    assert seen == [(i, sweeps) for i in range(sweeps)]
    assert rep["cycles"] == sweeps - 2 and rep["warmup_cycles"] == 2
    assert rep["particles"] == cfg.num_persistent + cfg.num_birth
    assert rep["persistent_particles"] == cfg.num_persistent
    assert rep["birth_particles"] == cfg.num_birth and rep["cells"] == cfg.num_cells
    assert set(rep["stages"]) == set(STAGES)
    for stage in rep["stages"].values():
        assert 0 <= stage["median_ms"] <= stage["p90_ms"]
    assert 0 < rep["median_ms"] <= rep["p90_ms"]
    for key in ("copy_bandwidth_gbps", "floor_ms", "ratio_to_floor", "ratio_to_realtime"):
        assert math.isfinite(rep[key]) and rep[key] > 0, key
    traffic_b = BYTES_PER_PARTICLE * rep["particles"] + BYTES_PER_CELL * rep["cells"]
    assert math.isclose(rep["floor_ms"], traffic_b / (rep["copy_bandwidth_gbps"] * 1e9) * 1e3)
    assert math.isclose(rep["ratio_to_floor"], rep["median_ms"] / rep["floor_ms"])
    assert math.isclose(rep["ratio_to_realtime"], rep["median_ms"] / REAL_TIME_MS)
    out = rep["keyframe_output"]
    # keyframes at 0, 0.5 and 1 s; the first lies in the warm-up
    assert out["keyframes"] == SynthConfig(duration_s=1.0).num_keyframes - 1
    assert out["velocity_fusion"] == cfg.velocity_fusion and 0 < out["median_ms"] <= out["p90_ms"]
