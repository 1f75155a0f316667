"""Reading LiDAR point clouds with checks that turn bad files into one clear error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.errors import SensorDataError
from dogm_pipeline.sensors.records import LidarSweep

#: nuScenes LIDAR_TOP ``.pcd.bin``: float32 x, y, z, intensity, ring per point.
LIDAR_DIMS = 5
_BYTES_PER_POINT = LIDAR_DIMS * 4


def read_lidar_file(
    path: Path, *, token: str = "", is_key_frame: bool | None = None
) -> NDArray[np.float32]:
    """(N, 5) float32 points (x, y, z in the sensor frame in metres, intensity, ring).

    The byte layout is the one ``LidarPointCloud.from_file`` of the devkit reads; this keeps
    the ring column, which the devkit drops, and checks the file first.

    Raises:
        SensorDataError: the file is missing, empty, truncated or holds NaN/inf values.
    """
    where = f"{path}" + (f" (sample_data {token})" if token else "")
    if not path.is_file():
        if is_key_frame:
            hint = "restore it: every LiDAR rate reads the keyframes' files"
        elif is_key_frame is None:
            hint = (
                "restore it, or run with --lidar-rate keyframes if only sweep files "
                "(non-keyframes) are absent"
            )
        else:
            hint = "restore sweeps/, or run with --lidar-rate keyframes (keyframes only, 2 Hz)"
        raise SensorDataError(f"LiDAR file {where} is missing; {hint}")
    size = path.stat().st_size
    if size == 0:
        raise SensorDataError(f"LiDAR file {where} is empty (0 points); re-extract it")
    if size % _BYTES_PER_POINT:
        raise SensorDataError(
            f"LiDAR file {where} is truncated: {size} bytes is not a multiple of "
            f"{_BYTES_PER_POINT} (5 float32 per point); re-extract it"
        )
    points = np.fromfile(path, dtype=np.float32).reshape(-1, LIDAR_DIMS)
    bad = ~np.isfinite(points[:, :4]).all(axis=1)
    if bad.any():
        raise SensorDataError(
            f"LiDAR file {where} holds {int(bad.sum())} points with NaN or inf coordinates; "
            "the file is corrupt, re-extract it"
        )
    return points


def load_lidar_points(sweep: LidarSweep) -> NDArray[np.float32]:
    """(N, 5) float32 points of one sweep in its sensor frame; see :func:`read_lidar_file`."""
    return read_lidar_file(sweep.path, token=sweep.token, is_key_frame=sweep.is_key_frame)
