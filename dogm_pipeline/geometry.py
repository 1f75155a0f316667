"""Flat (SE(2)) poses and the BEV grid layout shared by every stage (CONVENTIONS.md §2).

Grid layout, for any grid with a centre pose (x, y, yaw) in the world:
    local frame: x forward (along the grid's yaw), y left, origin at the grid centre;
    index [row, col]: row grows along -x_local, col grows along -y_local;
    cell (r, c) has its centre at x_local = L/2 - (r + 0.5) * res, y_local = L/2 - (c + 0.5) * res.
Continuous pixel coordinates: row_px = (L/2 - x_local) / res, col_px = (L/2 - y_local) / res, so
cell (r, c) covers [r, r + 1) x [c, c + 1) and its centre is (r + 0.5, c + 0.5).

Vector fields on a grid are stored with channel 0 along columns (image right, -y_local) and
channel 1 along rows (image down, -x_local): the order of ``torch.nn.functional.grid_sample``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from data_schemas import v1
from dogm_pipeline.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class FlatPose:
    """A flat pose ``world_from_frame``: position in metres and yaw in radians (CCW from +x)."""

    x_m: float
    y_m: float
    yaw_rad: float

    @staticmethod
    def from_matrix(transform: NDArray[np.floating]) -> FlatPose:
        """Flat pose of a (4, 4) or (3, 3) homogeneous transform; z, roll and pitch dropped."""
        t = np.asarray(transform, dtype=np.float64)
        if t.shape == (4, 4):
            return FlatPose(
                x_m=float(t[0, 3]), y_m=float(t[1, 3]), yaw_rad=float(math.atan2(t[1, 0], t[0, 0]))
            )
        if t.shape == (3, 3):
            return FlatPose(
                x_m=float(t[0, 2]), y_m=float(t[1, 2]), yaw_rad=float(math.atan2(t[1, 0], t[0, 0]))
            )
        raise ValueError(f"expected a (4, 4) or (3, 3) transform, got shape {t.shape}")

    def matrix(self) -> NDArray[np.float64]:
        """(3, 3) float64 SE(2) matrix world_from_frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, -s, self.x_m], [s, c, self.y_m], [0.0, 0.0, 1.0]])

    def inverse(self) -> FlatPose:
        """frame_from_world."""
        return FlatPose.from_matrix(np.linalg.inv(self.matrix()))

    def compose(self, other: FlatPose) -> FlatPose:
        """self @ other."""
        return FlatPose.from_matrix(self.matrix() @ other.matrix())

    def relative_to(self, reference: FlatPose) -> FlatPose:
        """reference_from_self = inv(T_reference) @ T_self (absolute poses, no chaining)."""
        return FlatPose.from_matrix(np.linalg.inv(reference.matrix()) @ self.matrix())


def transform_points_2d(
    frame_b_from_a: NDArray[np.float64], xy_a: NDArray[np.floating]
) -> NDArray[np.float64]:
    """Apply a (3, 3) SE(2) matrix to (..., 2) points; returns (..., 2) float64."""
    xy = np.asarray(xy_a, dtype=np.float64)
    rot = frame_b_from_a[:2, :2]
    return xy @ rot.T + frame_b_from_a[:2, 2]


def rotate_vectors_2d(yaw_rad: float, vec: NDArray[np.floating]) -> NDArray[np.float64]:
    """Rotate (..., 2) vectors by yaw_rad (CCW)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    v = np.asarray(vec, dtype=np.float64)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


@dataclass(frozen=True, kw_only=True)
class GridSpec:
    """A square BEV grid: ``size_cells`` x ``size_cells`` cells of ``resolution_m``."""

    size_cells: int
    resolution_m: float

    def __post_init__(self) -> None:
        if self.size_cells <= 0:
            raise ConfigError(f"size_cells must be positive, got {self.size_cells}")
        if not self.resolution_m > 0:
            raise ConfigError(f"resolution_m must be positive, got {self.resolution_m}")

    @property
    def length_m(self) -> float:
        return self.size_cells * self.resolution_m

    @property
    def shape(self) -> tuple[int, int]:
        return (self.size_cells, self.size_cells)

    def local_to_pixel(self, xy_local: NDArray[np.floating]) -> NDArray[np.float64]:
        """(..., 2) local (x, y) metres -> (..., 2) continuous (row_px, col_px)."""
        xy = np.asarray(xy_local, dtype=np.float64)
        half = 0.5 * self.length_m
        return np.stack(
            [(half - xy[..., 0]) / self.resolution_m, (half - xy[..., 1]) / self.resolution_m],
            axis=-1,
        )

    def pixel_to_local(self, rc_px: NDArray[np.floating]) -> NDArray[np.float64]:
        """(..., 2) continuous (row_px, col_px) -> (..., 2) local (x, y) metres."""
        rc = np.asarray(rc_px, dtype=np.float64)
        half = 0.5 * self.length_m
        return np.stack(
            [half - rc[..., 0] * self.resolution_m, half - rc[..., 1] * self.resolution_m], axis=-1
        )

    def cell_centers_local(self) -> NDArray[np.float64]:
        """(H, W, 2) float64, local (x, y) metres of every cell centre."""
        idx = np.arange(self.size_cells, dtype=np.float64) + 0.5
        rr, cc = np.meshgrid(idx, idx, indexing="ij")
        return self.pixel_to_local(np.stack([rr, cc], axis=-1))


def local_vectors_to_grid_channels(vec_local: NDArray[np.floating]) -> NDArray[np.float64]:
    """(..., 2) local (vx, vy) -> (..., 2) grid channels (along cols, along rows) = (-vy, -vx)."""
    v = np.asarray(vec_local, dtype=np.float64)
    return np.stack([-v[..., 1], -v[..., 0]], axis=-1)


def grid_channels_to_local_vectors(vec_grid: NDArray[np.floating]) -> NDArray[np.float64]:
    """(..., 2) grid channels (along cols, along rows) -> (..., 2) local (vx, vy)."""
    v = np.asarray(vec_grid, dtype=np.float64)
    return np.stack([-v[..., 1], -v[..., 0]], axis=-1)


def world_vectors_to_grid_channels(
    vec_world: NDArray[np.floating], grid_yaw_rad: float
) -> NDArray[np.float64]:
    """(..., 2) world (vx, vy) -> (..., 2) channels of a grid whose local frame has grid_yaw_rad."""
    return local_vectors_to_grid_channels(rotate_vectors_2d(-grid_yaw_rad, vec_world))


def grid_channels_to_world_vectors(
    vec_grid: NDArray[np.floating], grid_yaw_rad: float
) -> NDArray[np.float64]:
    """Inverse of :func:`world_vectors_to_grid_channels`."""
    return rotate_vectors_2d(grid_yaw_rad, grid_channels_to_local_vectors(vec_grid))


#: The output grid of CONVENTIONS.md §2, as schema v1 declares it.
OUTPUT_GRID = GridSpec(size_cells=v1.GRID_CELLS, resolution_m=v1.GRID_RESOLUTION_M)
