"""Names of the nuScenes on-disk layout: tables and sensor channels. No devkit import here."""

from __future__ import annotations

#: The 13 tables of a nuScenes version folder, in the devkit's load order.
TABLES: tuple[str, ...] = (
    "category",
    "attribute",
    "visibility",
    "instance",
    "sensor",
    "calibrated_sensor",
    "ego_pose",
    "log",
    "scene",
    "sample",
    "sample_data",
    "sample_annotation",
    "map",
)
CAMERA_CHANNELS: tuple[str, ...] = (
    "CAM_FRONT",
    "CAM_FRONT_RIGHT",
    "CAM_BACK_RIGHT",
    "CAM_BACK",
    "CAM_BACK_LEFT",
    "CAM_FRONT_LEFT",
)
LIDAR_CHANNEL = "LIDAR_TOP"
#: nuScenes' visibility levels (the ``level`` of the visibility table): the share of the
#: object visible over the six camera images, 1 = 0-40 % ... 4 = 80-100 %.
VISIBILITY_LEVELS: dict[str, int] = {"v0-40": 1, "v40-60": 2, "v60-80": 3, "v80-100": 4}
