"""Depth-bin targets of the lift from the keyframe's LiDAR (an option beyond LSS).

LSS learns the depth distribution only through the BEV loss. With ``optim.depth_weight > 0``
training adds a cross entropy between the predicted depth softmax of every feature pixel and
the depth bin of the nearest LiDAR point that projects into it (BEVDepth's idea, Li et al.
2023), which gives the lift a direct signal where the BEV loss only says "somewhere along this
ray". Evaluation and inference never read LiDAR.

Depth is the distance along the camera's optical axis, as for the frustum
(:mod:`~dogm_pipeline.semantics.camera.geometry`); pixels are continuous coordinates of the
original image, moved into the network input by the sample's augmentation.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.semantics.camera.config import LiftConfig
from dogm_pipeline.sensors.records import CameraFrame, Keyframe

#: Depth-bin target of a feature pixel that no LiDAR point projects into.
NO_DEPTH = -1


def lidar_world_points(
    keyframe: Keyframe, points_sensor: NDArray[np.float32]
) -> NDArray[np.float64]:
    """(N, 3) float64 world-frame points of the keyframe's LIDAR_TOP sweep.

    Args:
        keyframe: the keyframe (its LiDAR calibration and ego pose).
        points_sensor: (N, >= 3) points in the LiDAR sensor frame, metres.
    """
    world_from_lidar = keyframe.lidar.world_from_ego @ keyframe.lidar.ego_from_lidar
    xyz = points_sensor[:, :3].astype(np.float64)
    return xyz @ world_from_lidar[:3, :3].T + world_from_lidar[:3, 3]


def depth_bin_target(
    points_world: NDArray[np.float64],
    camera: CameraFrame,
    input_from_image: NDArray[np.float64],
    lift: LiftConfig,
) -> NDArray[np.int64]:
    """(fH, fW) int64 depth bin of the nearest point seen by each feature pixel of one camera
    (:data:`NO_DEPTH` where none is, or where the nearest is outside the bins).

    Args:
        points_world: (N, 3) world-frame points, metres.
        camera: the camera (intrinsics, extrinsics and its own ego pose).
        input_from_image: (3, 3) original-image pixels -> network-input pixels.
        lift: input size, feature stride and depth bins.
    """
    world_from_camera = camera.world_from_ego @ camera.ego_from_camera
    rot, trans = world_from_camera[:3, :3], world_from_camera[:3, 3]
    cam = (points_world - trans) @ rot  # rot.T applied to each row
    depth = cam[:, 2]
    front = depth > 1e-3
    cam, depth = cam[front], depth[front]
    pix = cam @ camera.intrinsics.T
    u, v = pix[:, 0] / depth, pix[:, 1] / depth
    inside = (u >= 0) & (u < camera.width_px) & (v >= 0) & (v < camera.height_px)
    u, v, depth = u[inside], v[inside], depth[inside]
    uv1 = np.stack([u, v, np.ones_like(u)])
    inp = input_from_image @ uv1
    fh, fw = lift.feature_shape
    col = np.floor(inp[0] / lift.feature_stride).astype(np.int64)
    row = np.floor(inp[1] / lift.feature_stride).astype(np.int64)
    keep = (col >= 0) & (col < fw) & (row >= 0) & (row < fh)
    nearest = np.full(fh * fw, np.inf)
    np.minimum.at(nearest, row[keep] * fw + col[keep], depth[keep])
    bins = np.floor((nearest - lift.depth_min_m) / lift.depth_step_m)
    valid = np.isfinite(bins) & (bins >= 0) & (bins < lift.depth_bins)
    out = np.full(fh * fw, NO_DEPTH, dtype=np.int64)
    out[valid] = bins[valid].astype(np.int64)
    return out.reshape(fh, fw)
