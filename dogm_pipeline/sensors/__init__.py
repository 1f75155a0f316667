"""Sensor access: the only package that imports nuscenes-devkit."""

from dogm_pipeline.sensors.nuscenes_reader import (
    CAMERA_CHANNELS,
    NuScenesReader,
    SceneInfo,
    check_dataroot,
    transform_matrix,
)
from dogm_pipeline.sensors.points import load_lidar_points, read_lidar_file
from dogm_pipeline.sensors.records import (
    BoxAnnotation,
    CameraFrame,
    Keyframe,
    LidarSweep,
    SceneRecord,
)
from dogm_pipeline.sensors.splits import scene_split, split_rule

__all__ = [
    "CAMERA_CHANNELS",
    "BoxAnnotation",
    "CameraFrame",
    "Keyframe",
    "LidarSweep",
    "NuScenesReader",
    "SceneInfo",
    "SceneRecord",
    "check_dataroot",
    "load_lidar_points",
    "read_lidar_file",
    "scene_split",
    "split_rule",
    "transform_matrix",
]
