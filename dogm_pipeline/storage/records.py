"""Plain numpy records that the pipeline hands to the store (no zarr here)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, kw_only=True)
class ScenePlan:
    """Where a scene's windows go, fixed from the tables before any filtering."""

    name: str
    split: str
    keyframes: int
    window_start: int
    window_stop: int

    @property
    def num_windows(self) -> int:
        return self.window_stop - self.window_start

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "split": self.split,
            "keyframes": self.keyframes,
            "window_start": self.window_start,
            "window_stop": self.window_stop,
        }

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ScenePlan:
        return ScenePlan(
            name=str(d["name"]),
            split=str(d["split"]),
            keyframes=int(d["keyframes"]),
            window_start=int(d["window_start"]),
            window_stop=int(d["window_stop"]),
        )


@dataclass(frozen=True, kw_only=True)
class SceneArrays:
    """Per-keyframe arrays of one scene in the filter's frame (K keyframes, H x W filter grid).

    Attributes:
        states: (K, 4, H, W) float probabilities free, static, dynamic, unknown.
        velocity: (K, 2, H, W) float m/s, world-referenced, filter grid channels (col, row).
        velocity_cov: (K, 3, H, W) float (m/s)^2: var_u, var_v, cov_uv.
        velocity_valid: (K, H, W) bool.
        vehicle: (K, H, W) float GT coverage.
        instance: (K, H, W) int32 scene instance ids (1-based into instance_token).
        instance_token: (I,) str.
        grid_pose: (K, 3) float64 world x_m, y_m, yaw_rad of the grid centre.
        ego_pose: (K, 3) float64 world flat ego pose.
        timestamp_us: (K,) int64.
        sample_token: (K,) str.
        attributes: extra scene attributes (grid size, resolution, lidar rate, sweeps).
    """

    states: NDArray[Any]
    velocity: NDArray[Any]
    velocity_cov: NDArray[Any]
    velocity_valid: NDArray[np.bool_]
    vehicle: NDArray[Any]
    instance: NDArray[np.int32]
    instance_token: NDArray[np.object_]
    grid_pose: NDArray[np.float64]
    ego_pose: NDArray[np.float64]
    timestamp_us: NDArray[np.int64]
    sample_token: NDArray[np.object_]
    attributes: dict[str, Any]


@dataclass(frozen=True, kw_only=True)
class WindowArrays:
    """One window, shapes as the ``windows/`` arrays without their leading axis."""

    inputs: NDArray[Any]
    vehicle: NDArray[Any]
    flow: NDArray[Any]
    flow_valid: NDArray[np.bool_]
    instance: NDArray[np.int32]
    instance_dynamic: NDArray[np.bool_]
    instance_token: NDArray[np.object_]
    sample_token: NDArray[np.object_]
    timestamp_us: NDArray[np.int64]
    frame_pose: NDArray[np.float64]

    def ground_truth_fields(self) -> dict[str, NDArray[Any]]:
        """The arrays that ``regen-flow`` replaces."""
        return {
            "vehicle": self.vehicle,
            "flow": self.flow,
            "flow_valid": self.flow_valid,
            "instance": self.instance,
            "instance_dynamic": self.instance_dynamic,
            "instance_token": self.instance_token,
        }
