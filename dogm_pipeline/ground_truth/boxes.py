"""Vehicle boxes of a keyframe as flat (SE(2)) arrays."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.geometry import FlatPose
from dogm_pipeline.sensors.records import BoxAnnotation


@dataclass(frozen=True, kw_only=True)
class FlatBoxes:
    """N boxes in one frame (world or a grid's local frame).

    Attributes:
        center_m: (N, 2) float64 box centres x, y in metres.
        yaw_rad: (N,) float64 yaw of the length axis, CCW from +x.
        length_m: (N,) float64 extent along the yaw axis.
        width_m: (N,) float64 extent across it.
        velocity_mps: (N, 2) float64 velocity vx, vy (NaN when unknown).
        instance_tokens: N nuScenes instance tokens.
    """

    center_m: NDArray[np.float64]
    yaw_rad: NDArray[np.float64]
    length_m: NDArray[np.float64]
    width_m: NDArray[np.float64]
    velocity_mps: NDArray[np.float64]
    instance_tokens: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.instance_tokens)

    def in_frame(self, frame_from_world: FlatPose) -> FlatBoxes:
        """The boxes expressed in another frame (centres moved, yaws and velocities rotated)."""
        m = frame_from_world.matrix()
        c, s = m[0, 0], m[1, 0]
        rot = np.array([[c, -s], [s, c]])
        return FlatBoxes(
            center_m=self.center_m @ rot.T + m[:2, 2],
            yaw_rad=self.yaw_rad + frame_from_world.yaw_rad,
            length_m=self.length_m,
            width_m=self.width_m,
            velocity_mps=self.velocity_mps @ rot.T,
            instance_tokens=self.instance_tokens,
        )

    def corners(self) -> NDArray[np.float64]:
        """(N, 4, 2) float64 footprint corners, counter-clockwise."""
        half = np.stack([0.5 * self.length_m, 0.5 * self.width_m], axis=-1)
        signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
        local = signs[None] * half[:, None, :]
        c, s = np.cos(self.yaw_rad)[:, None], np.sin(self.yaw_rad)[:, None]
        x = c * local[..., 0] - s * local[..., 1]
        y = s * local[..., 0] + c * local[..., 1]
        return np.stack([x, y], axis=-1) + self.center_m[:, None, :]


def vehicle_boxes(boxes: Iterable[BoxAnnotation], categories: Iterable[str]) -> FlatBoxes:
    """The boxes of the given categories, in the world frame (flat: z, roll, pitch dropped)."""
    wanted = set(categories)
    chosen = [b for b in boxes if b.category_name in wanted]
    n = len(chosen)
    return FlatBoxes(
        center_m=np.array([b.center_world_m[:2] for b in chosen], dtype=np.float64).reshape(n, 2),
        yaw_rad=np.array([b.yaw_world_rad for b in chosen], dtype=np.float64).reshape(n),
        # nuScenes size is (width, length, height)
        length_m=np.array([b.size_wlh_m[1] for b in chosen], dtype=np.float64).reshape(n),
        width_m=np.array([b.size_wlh_m[0] for b in chosen], dtype=np.float64).reshape(n),
        velocity_mps=np.array([b.velocity_world_mps[:2] for b in chosen], dtype=np.float64).reshape(
            n, 2
        ),
        instance_tokens=tuple(b.instance_token for b in chosen),
    )
