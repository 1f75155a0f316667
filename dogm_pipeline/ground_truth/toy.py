"""Tiny hand-made scenes (ego poses, boxes, DOGM frames) for tests and benchmarks.

Records are built with the reader's types, so everything downstream runs unchanged on them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.geometry import FlatPose, GridSpec
from dogm_pipeline.sensors.records import BoxAnnotation, Keyframe, LidarSweep, SceneRecord

KEYFRAME_PERIOD_US = 500_000


@dataclass(frozen=True, kw_only=True)
class ToyBox:
    """A box at one keyframe, world frame."""

    instance: str
    x_m: float
    y_m: float
    yaw_rad: float = 0.0
    length_m: float = 4.5
    width_m: float = 2.0
    vx_mps: float = float("nan")
    vy_mps: float = float("nan")
    category: str = "vehicle.car"


def pose_matrix(pose: FlatPose) -> NDArray[np.float64]:
    """(4, 4) float64 world_from_ego of a flat pose (z = 0)."""
    m = np.eye(4)
    m[:2, :2] = pose.matrix()[:2, :2]
    m[0, 3], m[1, 3] = pose.x_m, pose.y_m
    return m


def toy_box(box: ToyBox, sample_token: str, index: int) -> BoxAnnotation:
    half = 0.5 * box.yaw_rad
    return BoxAnnotation(
        token=f"{sample_token}-ann{index}",
        sample_token=sample_token,
        instance_token=box.instance,
        category_name=box.category,
        center_world_m=np.array([box.x_m, box.y_m, 1.0]),
        size_wlh_m=np.array([box.width_m, box.length_m, 1.6]),
        yaw_world_rad=box.yaw_rad,
        rotation_wxyz=np.array([math.cos(half), 0.0, 0.0, math.sin(half)]),
        velocity_world_mps=np.array([box.vx_mps, box.vy_mps]),
        num_lidar_pts=10,
        attribute_names=(),
    )


def toy_keyframe(
    scene: str, index: int, ego: FlatPose, boxes: Sequence[ToyBox], t0_us: int = 1_000_000
) -> Keyframe:
    """Keyframe ``index`` of a toy scene: its LIDAR_TOP record at ``ego`` and its boxes."""
    token = f"{scene}-s{index:03d}"
    ts = t0_us + index * KEYFRAME_PERIOD_US
    lidar = LidarSweep(
        token=f"{token}-lidar",
        timestamp_us=ts,
        is_key_frame=True,
        sample_token=token,
        path=Path(f"/nonexistent/{token}.pcd.bin"),
        world_from_ego=pose_matrix(ego),
        ego_from_lidar=np.eye(4),
    )
    return Keyframe(
        sample_token=token,
        timestamp_us=ts,
        lidar=lidar,
        boxes=tuple(toy_box(b, token, i) for i, b in enumerate(boxes)),
    )


def toy_scene(
    name: str, ego_poses: Sequence[FlatPose], boxes: Sequence[Sequence[ToyBox]]
) -> SceneRecord:
    """A scene of len(ego_poses) keyframes (2 Hz) with the given boxes per keyframe."""
    kfs = tuple(
        toy_keyframe(name, i, p, b) for i, (p, b) in enumerate(zip(ego_poses, boxes, strict=True))
    )
    return SceneRecord(
        name=name,
        token=f"{name}-token",
        log_location="toy",
        keyframes=kfs,
        lidar=tuple(k.lidar for k in kfs),
        lidar_rate="keyframes",
    )


def turning_ego(
    num_keyframes: int, speed_mps: float = 8.0, yaw_rate_rps: float = 0.3
) -> list[FlatPose]:
    """Ego poses of a car driving at constant speed and yaw rate, 2 Hz."""
    poses, x, y, yaw = [], 100.0, -50.0, 0.4
    dt = KEYFRAME_PERIOD_US * 1e-6
    for _ in range(num_keyframes):
        poses.append(FlatPose(x_m=x, y_m=y, yaw_rad=yaw))
        x += speed_mps * dt * math.cos(yaw + 0.5 * yaw_rate_rps * dt)
        y += speed_mps * dt * math.sin(yaw + 0.5 * yaw_rate_rps * dt)
        yaw += yaw_rate_rps * dt
    return poses


@dataclass(frozen=True, kw_only=True)
class ToyDogmFrame:
    """A DOGM frame with the fields of the filter's ``DogmFrame``."""

    timestamp_us: int
    sample_token: str
    grid: GridSpec
    grid_pose: FlatPose
    states: NDArray[np.float32]
    velocity: NDArray[np.float32]
    velocity_cov: NDArray[np.float32]
    velocity_valid: NDArray[np.bool_]


def toy_dogm_frame(
    keyframe: Keyframe,
    grid: GridSpec,
    *,
    occupied_world_m: Sequence[tuple[float, float, float]] = (),
    velocity_world_mps: tuple[float, float] = (0.0, 0.0),
    dynamic: bool = False,
) -> ToyDogmFrame:
    """A world-aligned DOGM frame centred on the keyframe's ego: free everywhere except
    discs ``(x, y, radius)`` of occupied cells (static, or dynamic with a uniform velocity)."""
    ego = FlatPose.from_matrix(keyframe.lidar.world_from_ego)
    pose = FlatPose(x_m=ego.x_m, y_m=ego.y_m, yaw_rad=0.0)
    h, w = grid.shape
    states = np.zeros((4, h, w), np.float32)
    states[0] = 0.9
    states[3] = 0.1
    xy = grid.cell_centers_local() + np.array([pose.x_m, pose.y_m])
    for x, y, radius in occupied_world_m:
        disc = np.hypot(xy[..., 0] - x, xy[..., 1] - y) <= radius
        states[:, disc] = 0.0
        states[2 if dynamic else 1, disc] = 1.0
    vel = np.zeros((2, h, w), np.float32)
    # world (vx, vy) -> yaw-0 grid channels (col, row) = (-vy, -vx)
    vel[0] = -velocity_world_mps[1]
    vel[1] = -velocity_world_mps[0]
    return ToyDogmFrame(
        timestamp_us=keyframe.timestamp_us,
        sample_token=keyframe.sample_token,
        grid=grid,
        grid_pose=pose,
        states=states,
        velocity=vel,
        velocity_cov=np.full((3, h, w), 0.25, np.float32),
        velocity_valid=np.ones((h, w), bool),
    )
