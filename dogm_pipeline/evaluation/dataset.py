"""The filter run over a dataroot's scenes and scored against its truth (``dogm eval-filter``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from dogm_pipeline.evaluation.annotations import score_annotations
from dogm_pipeline.evaluation.counts import EvalCounts
from dogm_pipeline.evaluation.synthetic_truth import score_synthetic
from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.frames import iter_scene
from dogm_pipeline.synthetic.truth import TRUTH_DIR


def evaluate_dataset(
    dataroot: Path,
    version: str,
    config: FilterConfig,
    *,
    scenes: Sequence[str] | None = None,
    on_scene: Callable[[str, int, int], None] | None = None,
) -> dict[str, Any]:
    """Run the filter on the scenes of a dataroot and score it; returns the report dict."""
    from dogm_pipeline.sensors.nuscenes_reader import NuScenesReader

    reader = NuScenesReader(dataroot, version)
    names = list(scenes) if scenes else reader.scene_names()
    truth_dir = Path(dataroot) / TRUTH_DIR
    synthetic = truth_dir.is_dir()
    counts = EvalCounts()
    for i, name in enumerate(names):
        scene = reader.scene(name)
        frames = iter_scene(scene, config)  # scored as they come, not kept
        if synthetic:
            score_synthetic(frames, truth_dir / f"{name}.npz", counts)
        else:
            score_annotations(frames, scene, counts)
        counts.scenes.append(name)
        if on_scene is not None:
            on_scene(name, i, len(names))
    report = counts.report()
    report["truth"] = TRUTH_DIR if synthetic else "annotations"
    report["lidar_rate"] = scene.lidar_rate if names else ""
    return report
