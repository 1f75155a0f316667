"""A perfect sensor for scenario tests: known boxes rasterised straight into masses.

No occlusion, no noise: cells whose centre lies inside a box get ``occupied_mass``, every
other cell ``free_mass``. Used to test the filter apart from the LiDAR model.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.geometry import GridSpec


def box_mask(
    grid: GridSpec, grid_center_xy_m: tuple[float, float], boxes: NDArray[np.floating]
) -> NDArray[np.bool_]:
    """(H, W) bool: cell centres inside any of the (M, 5) boxes (x, y, yaw, length, width),
    world frame, metres / radians, on a world-aligned grid centred at grid_center_xy_m."""
    size = grid.size_cells
    res = grid.resolution_m
    half = 0.5 * grid.length_m
    mask = np.zeros(grid.shape, dtype=bool)
    for bx, by, yaw, length, width in np.asarray(boxes, dtype=np.float64).reshape(-1, 5):
        c, s = np.cos(yaw), np.sin(yaw)
        ex = 0.5 * (abs(c) * length + abs(s) * width)  # half extents of the bounding box
        ey = 0.5 * (abs(s) * length + abs(c) * width)
        lx = bx - grid_center_xy_m[0]
        ly = by - grid_center_xy_m[1]
        r0 = max(int(np.floor((half - lx - ex) / res)), 0)
        r1 = min(int(np.ceil((half - lx + ex) / res)) + 1, size)
        c0 = max(int(np.floor((half - ly - ey) / res)), 0)
        c1 = min(int(np.ceil((half - ly + ey) / res)) + 1, size)
        if r0 >= r1 or c0 >= c1:
            continue
        xs = half - (np.arange(r0, r1) + 0.5) * res - lx
        ys = half - (np.arange(c0, c1) + 0.5) * res - ly
        dx = xs[:, None]
        dy = ys[None, :]
        u = c * dx + s * dy
        v = -s * dx + c * dy
        mask[r0:r1, c0:c1] |= (np.abs(u) <= 0.5 * length) & (np.abs(v) <= 0.5 * width)
    return mask


def box_mask_reference(
    grid: GridSpec, grid_center_xy_m: tuple[float, float], boxes: NDArray[np.floating]
) -> NDArray[np.bool_]:
    """Whole-grid version of :func:`box_mask` (slow; for tests)."""
    centers = grid.cell_centers_local()
    dx0 = centers[..., 0] + grid_center_xy_m[0]
    dy0 = centers[..., 1] + grid_center_xy_m[1]
    mask = np.zeros(grid.shape, dtype=bool)
    for bx, by, yaw, length, width in np.asarray(boxes, dtype=np.float64).reshape(-1, 5):
        c, s = np.cos(yaw), np.sin(yaw)
        dx = dx0 - bx
        dy = dy0 - by
        mask |= (np.abs(c * dx + s * dy) <= 0.5 * length) & (
            np.abs(-s * dx + c * dy) <= 0.5 * width
        )
    return mask


def perfect_measurement(
    grid: GridSpec,
    grid_center_xy_m: tuple[float, float],
    boxes: NDArray[np.floating],
    *,
    occupied_mass: float = 0.95,
    free_mass: float = 0.8,
    clip: float = 1e-4,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(m_occ, m_free) (H, W) float32 of a perfect sensor seeing ``boxes`` (see box_mask)."""
    mask = box_mask(grid, grid_center_xy_m, boxes)
    z_occ = np.where(mask, occupied_mass, clip).astype(np.float32)
    z_free = np.where(mask, clip, free_mass).astype(np.float32)
    return z_occ, z_free
