"""The store the benchmarks read when the user names none: one synthetic 8 s scene."""

from __future__ import annotations

from pathlib import Path

from dogm_pipeline.filter import FilterConfig
from dogm_pipeline.preprocess import PreprocessConfig, preprocess
from dogm_pipeline.synthetic import VERSION, SynthConfig, write_world

#: the world of the benchmark store (small images: the loader reads no camera)
BENCHMARK_WORLD = SynthConfig(num_scenes=1, duration_s=8.0, seed=1, camera_scale=0.05)


def benchmark_store(tmp: Path) -> Path:
    """Write :data:`BENCHMARK_WORLD` under ``tmp`` and preprocess it (small filter preset,
    keyframes) into ``tmp/store.zarr``; returns the store's path."""
    world = tmp / "world"
    write_world(world, BENCHMARK_WORLD)
    out = tmp / "store.zarr"
    preprocess(
        world,
        VERSION,
        out,
        PreprocessConfig(filter=FilterConfig.small(), lidar_rate="keyframes", semantics="gt"),
    )
    return out
