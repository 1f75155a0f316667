"""The filter run over a dataroot's scenes and scored against its truth (``dogm eval-filter``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast, get_args

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.evaluation.annotations import score_annotations
from dogm_pipeline.evaluation.counts import EvalCounts
from dogm_pipeline.evaluation.pictures import KeyframePictures
from dogm_pipeline.evaluation.synthetic_truth import score_synthetic
from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.frames import iter_scene
from dogm_pipeline.provenance import environment
from dogm_pipeline.sensors.records import LidarSweep
from dogm_pipeline.synthetic.truth import TRUTH_DIR

if TYPE_CHECKING:
    from dogm_pipeline.sensors.nuscenes_reader import LidarRate


def check_lidar_rate(value: str) -> LidarRate:
    """``value`` as a LiDAR rate of ``NuScenesReader.scene`` (auto, sweeps, keyframes).

    Raises:
        ConfigError: any other value.
    """
    from dogm_pipeline.sensors import nuscenes_reader

    rates = get_args(nuscenes_reader.LidarRate)
    if value not in rates:
        raise ConfigError(f"--lidar-rate must be one of {', '.join(rates)}, got {value!r}")
    return cast("LidarRate", value)


def evaluate_dataset(
    dataroot: Path,
    version: str,
    config: FilterConfig,
    *,
    scenes: Sequence[str] | None = None,
    lidar_rate: str = "auto",
    on_scene: Callable[[str, int, int], None] | None = None,
    pictures: KeyframePictures | None = None,
) -> dict[str, Any]:
    """Run the filter on the scenes of a dataroot and score it; returns the report dict.

    ``lidar_rate``: the LiDAR records the filter reads (``NuScenesReader.scene``):
    ``"sweeps"`` (20 Hz, every file required), ``"keyframes"`` (2 Hz) or ``"auto"``
    (sweeps where every file is present); the report's ``lidar_rate`` says what was read.
    ``pictures``: offered every scored keyframe (write them afterwards).
    """
    from dogm_pipeline.sensors.nuscenes_reader import NuScenesReader

    rate = check_lidar_rate(lidar_rate)
    reader = NuScenesReader(dataroot, version)
    names = list(scenes) if scenes else reader.scene_names()
    truth_dir = Path(dataroot) / TRUTH_DIR
    synthetic = truth_dir.is_dir()
    counts = EvalCounts()
    # the occupied measurement cells of the newest keyframe, for the breakdown: written
    # before its frame is yielded (iter_scene's on_measure), read when it is scored
    measured: dict[int, NDArray[np.bool_]] = {}

    def keep(sweep: LidarSweep, z_occ: NDArray[np.float32], _: NDArray[np.float32]) -> None:
        if sweep.is_key_frame:
            measured.clear()
            measured[sweep.timestamp_us] = z_occ >= 0.5

    for i, name in enumerate(names):
        scene = reader.scene(name, lidar_rate=rate)
        frames = iter_scene(scene, config, on_measure=keep)  # scored as they come, not kept
        if synthetic:
            # the keyframe sweep's returns on each object (the annotations' num_lidar_pts)
            hits = {
                kf.timestamp_us: {b.instance_token: b.num_lidar_pts for b in kf.boxes}
                for kf in scene.keyframes
            }
            score_synthetic(
                frames,
                truth_dir / f"{name}.npz",
                counts,
                measured=measured,
                pictures=pictures,
                lidar_points=hits,
            )
        else:
            score_annotations(frames, scene, counts, measured=measured, pictures=pictures)
        counts.scenes.append(name)
        if on_scene is not None:
            on_scene(name, i, len(names))
    report = counts.report()
    report["truth"] = TRUTH_DIR if synthetic else "annotations"
    report["lidar_rate"] = scene.lidar_rate if names else ""
    # the figures can move with the machine and the packages (docs/filter.md)
    report["environment"] = environment()
    return report
