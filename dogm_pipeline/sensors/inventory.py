"""What a dataroot holds (``dogm info``): scenes, keyframes, LiDAR files, boxes per class."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from dogm_pipeline.sensors.nuscenes_reader import NuScenesReader


def dataroot_inventory(dataroot: Path, version: str) -> dict[str, object]:
    """Scenes, keyframes, LiDAR records present/missing and annotations per class."""
    reader = NuScenesReader(dataroot, version)
    scenes = [reader.scene_info(name) for name in reader.scene_names()]
    per_class: Counter[str] = Counter()
    for s in scenes:
        per_class.update(s.annotations)
    return {
        "dataroot": str(reader.dataroot),
        "version": version,
        "scenes": [
            {
                "name": s.name,
                "split": s.split,
                "keyframes": s.keyframes,
                "lidar_records": s.lidar_sweeps,
                "lidar_files_present": s.lidar_files_present,
                "lidar_files_missing": s.lidar_sweeps - s.lidar_files_present,
            }
            for s in scenes
        ],
        "keyframes": sum(s.keyframes for s in scenes),
        "lidar_records": sum(s.lidar_sweeps for s in scenes),
        "lidar_files_present": sum(s.lidar_files_present for s in scenes),
        "annotations": dict(sorted(per_class.items())),
    }
