"""``dogm bench preprocess``: seconds of processing per second of scene, stage by stage.

One scene is preprocessed by the real code path (:func:`dogm_pipeline.preprocess.preprocess`,
one worker, in this process) ``repeats`` times into fresh stores; the stages are timed where
they run (:mod:`dogm_pipeline.preprocess.clock`). The last run is the steady state (numba
kernels loaded, tables read); the first run's total shows the first-scene penalty of a process.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.preprocess import PreprocessConfig, preprocess
from dogm_pipeline.preprocess.clock import STAGES, StageClock, measuring, stage
from dogm_pipeline.preprocess.numba_cache import counts_since, kernel_cache_counts
from dogm_pipeline.provenance import environment
from dogm_pipeline.synthetic import VERSION, SynthConfig, write_world

#: the world benchmarked when the user names no dataroot: one 8 s scene, 20 Hz LiDAR
BENCHMARK_WORLD = SynthConfig(num_scenes=1, duration_s=8.0, seed=1, cameras=False)


@contextlib.contextmanager
def _filter_stages(cycle_ms: dict[str, list[float]]) -> Iterator[None]:
    """Time the sensor model and the keyframe output inside the filter's scene loop, and
    collect the filter's own per-stage cycle times (``ParticleFilter.timings_ms``).

    The filter package has no clock hook of its own: its sensor model and output builder are
    wrapped for the benchmark's run and restored after it.
    """
    from dogm_pipeline.filter import frames
    from dogm_pipeline.filter.particle_filter import ParticleFilter
    from dogm_pipeline.filter.sensor_model import InverseSensorModel

    measure, output, step = (
        InverseSensorModel.measure,
        frames.frame_from_filter,
        ParticleFilter.step,
    )

    def timed_measure(self: Any, *args: Any, **kwargs: Any) -> Any:
        with stage("sensor_model"):
            return measure(self, *args, **kwargs)

    def timed_output(*args: Any, **kwargs: Any) -> Any:
        with stage("keyframe_output"):
            return output(*args, **kwargs)

    def recorded_step(self: ParticleFilter, *args: Any, **kwargs: Any) -> None:
        step(self, *args, **kwargs)
        for name, ms in self.timings_ms.items():
            cycle_ms.setdefault(name, []).append(float(ms))

    InverseSensorModel.measure = timed_measure  # type: ignore[method-assign]
    frames.frame_from_filter = timed_output
    ParticleFilter.step = recorded_step  # type: ignore[method-assign]
    try:
        yield
    finally:
        InverseSensorModel.measure = measure  # type: ignore[method-assign]
        frames.frame_from_filter = output
        ParticleFilter.step = step  # type: ignore[method-assign]


def _reset_peak_rss() -> bool:
    """Reset this process's peak resident set (Linux: ``clear_refs`` 5); False where that is
    not possible, so the last run's peak cannot be told from the process's."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def _peak_rss_mb() -> float | None:
    """The process's peak resident set since the last reset (``VmHWM``), MB."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def _per_scene_second(clock: StageClock, scene_s: float) -> dict[str, dict[str, float | int]]:
    wall_total = sum(clock.wall_s.values())
    return {
        name: {
            "wall_s": clock.wall_s[name],
            "cpu_s": clock.cpu_s[name],
            "wall_s_per_scene_s": clock.wall_s[name] / scene_s,
            "cpu_s_per_scene_s": clock.cpu_s[name] / scene_s,
            "wall_share": clock.wall_s[name] / wall_total if wall_total > 0 else 0.0,
            "calls": clock.calls[name],
        }
        for name in STAGES
    }


def bench_preprocess(
    dataroot: Path | None = None,
    version: str | None = None,
    scene: str | None = None,
    config: PreprocessConfig | None = None,
    *,
    repeats: int = 2,
    world: SynthConfig = BENCHMARK_WORLD,
) -> dict[str, Any]:
    """Preprocess one scene ``repeats`` times and time every stage of the last run.

    Args:
        dataroot, version: the nuScenes dataroot; None writes ``world`` to a temp folder.
        scene: the scene's name (default: the first of the dataroot).
        config: the preprocess config (default: ``PreprocessConfig()``).
        repeats: runs of the scene in this process; the last one is reported per stage.

    Returns:
        ``stages``: per stage wall and CPU seconds, both per second of scene, wall share and
        calls; ``total`` and ``first_run`` (the same sums of the first run, and its numba
        kernels: loaded from the cache or compiled, see :mod:`.numba_cache`); ``filter_stages_ms``:
        the median per cycle of each stage of the filter's own cycle timing; ``peak_rss_mb``:
        the peak resident memory of the last run (None where the OS cannot tell); the
        scene's seconds, sweeps, keyframes and windows; the load average before and after.
    """
    if repeats < 1:
        raise ConfigError(f"repeats must be >= 1, got {repeats}")
    if (dataroot is None) != (version is None):
        raise ConfigError("give both --dataroot and --version, or neither (a synthetic world)")
    cfg = config if config is not None else PreprocessConfig()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="dogm-bench-preprocess-") as tmp:
        root = Path(tmp)
        if dataroot is None:
            dataroot, version = root / "world", VERSION
            names = write_world(dataroot, world)
        else:
            from dogm_pipeline.sensors import NuScenesReader

            names = NuScenesReader(dataroot, str(version)).scene_names()
        name = scene if scene is not None else names[0]
        runs: list[tuple[StageClock, Any]] = []
        cycle_ms: dict[str, list[float]] = {}
        numba_first: dict[str, object] = {}
        peak_reset = False
        for r in range(repeats):
            if r == repeats - 1:
                peak_reset = _reset_peak_rss()
            clock = StageClock()
            cycle_ms.clear()
            kernels_before = kernel_cache_counts()
            with measuring(clock), _filter_stages(cycle_ms):
                summary = preprocess(
                    dataroot, str(version), root / f"store-{r}.zarr", cfg, scenes=[name]
                )
            if r == 0:
                numba_first = counts_since(kernels_before, kernel_cache_counts())
            result = summary.results[0]
            if result.status != "written":
                raise ConfigError(f"scene {name} was not written: {result.reason}")
            runs.append((clock, result))
    peak_mb = _peak_rss_mb() if peak_reset else None
    clock, result = runs[-1]
    first_clock, first = runs[0]
    scene_s = result.scene_seconds
    if scene_s <= 0:
        raise ConfigError(f"scene {name} lasts {scene_s} s; benchmark a scene of >= 2 keyframes")
    return {
        "environment": environment(),
        "dataroot": str(dataroot),
        "version": str(version),
        "scene": name,
        "scene_seconds": scene_s,
        "sweeps": result.sweeps,
        "windows": result.windows,
        "lidar_rate": cfg.lidar_rate,
        "semantics": cfg.semantics,
        "particles": cfg.filter.num_persistent + cfg.filter.num_birth,
        "filter_cells": cfg.filter.num_cells,
        "repeats": repeats,
        "stages": _per_scene_second(clock, scene_s),
        "total": {
            "wall_s": sum(clock.wall_s.values()),
            "cpu_s": sum(clock.cpu_s.values()),
            "wall_s_per_scene_s": sum(clock.wall_s.values()) / scene_s,
            "cpu_s_per_scene_s": sum(clock.cpu_s.values()) / scene_s,
        },
        "first_run": {
            "wall_s": sum(first_clock.wall_s.values()),
            "cpu_s": sum(first_clock.cpu_s.values()),
            "wall_s_per_scene_s": sum(first_clock.wall_s.values()) / first.scene_seconds,
            "numba": numba_first,
        },
        "filter_stages_ms": {k: float(np.median(v)) for k, v in cycle_ms.items() if v},
        "peak_rss_mb": peak_mb,
        "cpu_count": os.cpu_count(),
        "load_average": {"before": list(load_before), "after": list(os.getloadavg())},
    }
