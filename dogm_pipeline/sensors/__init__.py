"""Sensor access: the only package that imports nuscenes-devkit."""

from dogm_pipeline.sensors.records import (
    BoxAnnotation,
    CameraFrame,
    Keyframe,
    LidarSweep,
    SceneRecord,
)

__all__ = ["BoxAnnotation", "CameraFrame", "Keyframe", "LidarSweep", "SceneRecord"]
