"""Plain numpy records that the pipeline hands to the store (no zarr here)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, kw_only=True)
class SceneArrays:
    """Per-keyframe arrays of one scene in the filter's frame (K keyframes, H x W filter grid).

    An array with a keyframe axis is a (K, ...) numpy array or the list of its K keyframes'
    arrays (any float dtype for the float ones), which the store writes one keyframe at a
    time, cast to the stored dtype, so that the (K, ...) array is never made: for a 20 s
    scene the four filter grids are 0.5 GB (docs/throughput.md).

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

    states: NDArray[Any] | Sequence[NDArray[Any]]
    velocity: NDArray[Any] | Sequence[NDArray[Any]]
    velocity_cov: NDArray[Any] | Sequence[NDArray[Any]]
    velocity_valid: NDArray[np.bool_] | Sequence[NDArray[np.bool_]]
    vehicle: NDArray[Any] | Sequence[NDArray[Any]]
    instance: NDArray[np.int32] | Sequence[NDArray[np.int32]]
    instance_token: NDArray[np.object_]
    grid_pose: NDArray[np.float64]
    ego_pose: NDArray[np.float64]
    timestamp_us: NDArray[np.int64]
    sample_token: NDArray[np.object_]
    attributes: dict[str, Any]

    def fields(self) -> dict[str, NDArray[Any] | Sequence[NDArray[Any]]]:
        """The arrays by their ``scenes/<name>/`` array name."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name != "attributes"
        }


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

    def fields(self) -> dict[str, NDArray[Any]]:
        """The arrays by their ``windows/`` array name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
