"""Plain records the reader returns. No devkit import here: stages depend on these types only.

Frames: ``world_from_ego`` and ``ego_from_lidar`` are (4, 4) float64 homogeneous transforms in
metres (nuScenes' global and ego frames); point clouds are in the sensor frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, kw_only=True)
class LidarSweep:
    """One LIDAR_TOP ``sample_data`` record (a 20 Hz sweep or a 2 Hz keyframe)."""

    token: str
    timestamp_us: int
    is_key_frame: bool
    #: the ``sample`` token; for non-keyframe sweeps the sample they belong to in the devkit
    sample_token: str
    path: Path
    world_from_ego: NDArray[np.float64] = field(repr=False)
    ego_from_lidar: NDArray[np.float64] = field(repr=False)


@dataclass(frozen=True, kw_only=True)
class BoxAnnotation:
    """One ``sample_annotation`` in the world frame."""

    token: str
    sample_token: str
    instance_token: str
    category_name: str
    #: (3,) float64, world frame, metres
    center_world_m: NDArray[np.float64] = field(repr=False)
    #: (3,) float64 width, length, height in metres (nuScenes order)
    size_wlh_m: NDArray[np.float64] = field(repr=False)
    #: yaw of the box's length axis in the world frame, radians CCW from +x
    yaw_world_rad: float
    #: (4,) float64 quaternion w, x, y, z (world)
    rotation_wxyz: NDArray[np.float64] = field(repr=False)
    #: (2,) float64 world vx, vy in m/s from the devkit's ``box_velocity`` (NaN when unknown)
    velocity_world_mps: NDArray[np.float64] = field(repr=False)
    num_lidar_pts: int
    attribute_names: tuple[str, ...]
    #: nuScenes visibility level of the whole object over the six cameras: 1 (0-40 %
    #: visible), 2 (40-60 %), 3 (60-80 %), 4 (80-100 %); 0 where the record has none
    visibility_level: int = 0


@dataclass(frozen=True, kw_only=True)
class Keyframe:
    """One ``sample``: its LIDAR_TOP record and its boxes."""

    sample_token: str
    timestamp_us: int
    lidar: LidarSweep
    boxes: tuple[BoxAnnotation, ...]


@dataclass(frozen=True, kw_only=True)
class CameraFrame:
    """One camera ``sample_data`` record with its calibration."""

    token: str
    channel: str
    timestamp_us: int
    is_key_frame: bool
    path: Path
    #: (3, 3) float64 pinhole intrinsics in pixels
    intrinsics: NDArray[np.float64] = field(repr=False)
    ego_from_camera: NDArray[np.float64] = field(repr=False)
    world_from_ego: NDArray[np.float64] = field(repr=False)
    width_px: int
    height_px: int


@dataclass(frozen=True, kw_only=True)
class SceneRecord:
    """A scene: keyframes in time order and the LiDAR records chosen by ``lidar_rate``."""

    name: str
    token: str
    log_location: str
    keyframes: tuple[Keyframe, ...]
    #: LIDAR_TOP records in time order that the filter consumes (sweeps and keyframes, or
    #: keyframes only when sweep files are absent); keyframes are among them
    lidar: tuple[LidarSweep, ...]
    #: "sweeps" or "keyframes": what ``lidar`` holds
    lidar_rate: str
