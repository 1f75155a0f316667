"""Frustum geometry: feature pixels at every depth bin, moved into the keyframe's flat ego
frame with the devkit's intrinsics and extrinsics, the image augmentation undone (LSS).

Pixel coordinates are continuous: pixel (u, v) covers [u, u + 1) x [v, v + 1), its centre is
(u + 0.5, v + 0.5) (the synthetic renderer's convention; OpenCV's resize maps these by a
plain scale). The *flat ego frame* of a keyframe is its LIDAR_TOP ego pose with z kept and
roll and pitch dropped (x forward, y left, z up): the frame of the BEV targets
(CONVENTIONS.md §2), so that a splatted point and a box share one frame.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numpy.typing import NDArray

from dogm_pipeline.semantics.camera.config import LiftConfig
from dogm_pipeline.sensors.records import CameraFrame, Keyframe


def flat_ego_from_world(keyframe: Keyframe) -> NDArray[np.float64]:
    """(4, 4) float64 transform of world points into the keyframe's flat ego frame."""
    world_from_ego = keyframe.lidar.world_from_ego
    yaw = math.atan2(world_from_ego[1, 0], world_from_ego[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.eye(4)
    out[:3, :3] = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    out[:3, 3] = -out[:3, :3] @ world_from_ego[:3, 3]
    return out


def flat_ego_from_camera(camera: CameraFrame, keyframe: Keyframe) -> NDArray[np.float64]:
    """(4, 4) float64 camera frame (x right, y down, z forward) -> the keyframe's flat ego
    frame, through the world with the camera's own ego pose (its timestamp differs from the
    LiDAR's by up to ~40 ms: at 15 m/s that is 0.6 m)."""
    return flat_ego_from_world(keyframe) @ camera.world_from_ego @ camera.ego_from_camera


def frustum(lift: LiftConfig) -> torch.Tensor:
    """(D, fH, fW, 3) float32: (u, v, depth) of every feature pixel centre at every depth bin
    centre, in network-input pixels and metres."""
    fh, fw = lift.feature_shape
    s = lift.feature_stride
    depth = lift.depth_min_m + (torch.arange(lift.depth_bins, dtype=torch.float64) + 0.5) * (
        lift.depth_step_m
    )
    v = (torch.arange(fh, dtype=torch.float64) + 0.5) * s
    u = (torch.arange(fw, dtype=torch.float64) + 0.5) * s
    d, vv, uu = torch.meshgrid(depth, v, u, indexing="ij")
    return torch.stack([uu, vv, d], dim=-1).float()


def ego_points(
    frustum_uvd: torch.Tensor,
    input_from_image: torch.Tensor,
    intrinsics: torch.Tensor,
    ego_from_camera: torch.Tensor,
) -> torch.Tensor:
    """Frustum points in the flat ego frame.

    Args:
        frustum_uvd: (D, fH, fW, 3) from :func:`frustum`.
        input_from_image: (B, N, 3, 3) affine of original-image pixels to network-input
            pixels (the augmentation: resize, crop, flip, rotation).
        intrinsics: (B, N, 3, 3) pinhole intrinsics of the original image, pixels.
        ego_from_camera: (B, N, 4, 4) :func:`flat_ego_from_camera`.

    Returns:
        (B, N, D, fH, fW, 3) float32 x, y, z in metres, flat ego frame.
    """
    b, n = intrinsics.shape[:2]
    dtype = torch.float64  # inverse of the augmentation and intrinsics, then back to float32
    uv1 = torch.cat([frustum_uvd[..., :2], torch.ones_like(frustum_uvd[..., :1])], dim=-1)
    image_from_input = torch.linalg.inv(input_from_image.to(dtype))
    camera_from_image = torch.linalg.inv(intrinsics.to(dtype))
    pix = torch.einsum("bnij,dhwj->bndhwi", image_from_input, uv1.to(dtype))
    depth = frustum_uvd[..., 2].to(dtype)[None, None]
    ray = torch.einsum("bnij,bndhwj->bndhwi", camera_from_image, pix / pix[..., 2:3])
    cam = ray * depth[..., None]
    rot = ego_from_camera[..., :3, :3].to(dtype)
    trans = ego_from_camera[..., :3, 3].to(dtype)
    out = torch.einsum("bnij,bndhwj->bndhwi", rot, cam) + trans[:, :, None, None, None, :]
    return out.float().reshape(b, n, *frustum_uvd.shape[:3], 3)
