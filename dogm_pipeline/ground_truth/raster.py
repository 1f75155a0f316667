"""Box footprints rasterised with sub-cell coverage on any grid (CONVENTIONS.md §4).

The numba kernel :func:`_footprint_kernel` and its plain-numpy twin :func:`_footprints_numpy`
compute the same floating-point operations in the same order, so their results are equal
bit for bit (the parity test checks it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.geometry import GridSpec
from dogm_pipeline.ground_truth.boxes import FlatBoxes


@dataclass(frozen=True, kw_only=True)
class Footprints:
    """Rasterised boxes on one grid.

    Attributes:
        coverage: (H, W) float32 in [0, 1], fraction of the cell inside the union of boxes.
        owner: (H, W) int32 index of the box covering most of the cell, -1 where none.
        owner_coverage: (H, W) float32 coverage of the cell by its owner alone.
    """

    coverage: NDArray[np.float32]
    owner: NDArray[np.int32]
    owner_coverage: NDArray[np.float32]


def _cell_bounds(boxes_local: FlatBoxes, grid: GridSpec) -> NDArray[np.int64]:
    """(N, 4) int64 cell range ``r0, r1, c0, c1`` (end exclusive, clipped to the grid) of
    each box's bounding rectangle; empty (r0 >= r1 or c0 >= c1) when it misses the grid."""
    h, w = grid.shape
    if not len(boxes_local):
        return np.zeros((0, 4), np.int64)
    rc = grid.local_to_pixel(boxes_local.corners())  # (N, 4, 2) row_px, col_px
    bounds = np.empty((len(boxes_local), 4), np.int64)
    bounds[:, 0] = np.maximum(np.floor(rc[:, :, 0].min(axis=1)), 0)
    bounds[:, 1] = np.minimum(np.ceil(rc[:, :, 0].max(axis=1)), h)
    bounds[:, 2] = np.maximum(np.floor(rc[:, :, 1].min(axis=1)), 0)
    bounds[:, 3] = np.minimum(np.ceil(rc[:, :, 1].max(axis=1)), w)
    return bounds


@numba.njit(cache=True)
def _footprint_kernel(
    bounds: np.ndarray,
    center_m: np.ndarray,
    cos_yaw: np.ndarray,
    sin_yaw: np.ndarray,
    half_length_m: np.ndarray,
    half_width_m: np.ndarray,
    half_grid_m: float,
    resolution_m: float,
    samples: int,
    union: np.ndarray,
    best: np.ndarray,
    owner: np.ndarray,
    coverage: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Boxes in order: each sub-sample inside a box marks ``union``; a cell goes to the box
    with strictly more sub-samples inside than any earlier one (``best``, ``owner``); then
    the coverage of every touched cell is its share of marked sub-samples.

    ``union`` (H*S, W*S) bool, ``best`` (H, W) int32 and ``coverage`` (H, W) float32 come
    zeroed, ``owner`` (H, W) int32 filled with -1.
    """
    s = samples
    for i in range(bounds.shape[0]):
        r0, r1, c0, c1 = bounds[i, 0], bounds[i, 1], bounds[i, 2], bounds[i, 3]
        if r0 >= r1 or c0 >= c1:
            continue
        cx, cy = center_m[i, 0], center_m[i, 1]
        co, si = cos_yaw[i], sin_yaw[i]
        hl, hw = half_length_m[i], half_width_m[i]
        # the products with y of each column sub-sample, once per box (the same products
        # the twin forms: along = co * x + si * y, across = -si * x + co * y)
        m = (c1 - c0) * s
        si_y = np.empty(m)
        co_y = np.empty(m)
        for k in range(m):
            y = half_grid_m - ((c0 * s + k) + 0.5) / s * resolution_m - cy
            si_y[k] = si * y
            co_y[k] = co * y
        counts = np.zeros(c1 - c0, np.int32)
        for r in range(r0, r1):
            counts[:] = 0
            for a in range(s):
                x = half_grid_m - ((r * s + a) + 0.5) / s * resolution_m - cx
                co_x = co * x
                si_x = -si * x
                row = r * s + a
                for k in range(m):
                    if abs(co_x + si_y[k]) <= hl and abs(si_x + co_y[k]) <= hw:
                        counts[k // s] += 1
                        union[row, c0 * s + k] = True
            for c in range(c0, c1):
                if counts[c - c0] > best[r, c]:
                    best[r, c] = counts[c - c0]
                    owner[r, c] = i
    n = s * s
    for i in range(bounds.shape[0]):
        r0, r1, c0, c1 = bounds[i, 0], bounds[i, 1], bounds[i, 2], bounds[i, 3]
        for r in range(r0, r1):
            for c in range(c0, c1):
                marked = 0
                for a in range(s):
                    for b in range(s):
                        if union[r * s + a, c * s + b]:
                            marked += 1
                coverage[r, c] = np.float32(marked / n)


def _footprints_numpy(
    boxes_local: FlatBoxes, grid: GridSpec, supersample: int, bounds: NDArray[np.int64]
) -> tuple[NDArray[np.float32], NDArray[np.int32], NDArray[np.int32]]:
    """Plain-numpy twin of :func:`_footprint_kernel`: (coverage, owner, best)."""
    h, w = grid.shape
    s = supersample
    union = np.zeros((h * s, w * s), dtype=bool)
    best = np.zeros((h, w), dtype=np.int32)
    owner = np.full((h, w), -1, dtype=np.int32)
    res = grid.resolution_m
    touched: list[tuple[int, int, int, int]] = []
    for i in range(len(boxes_local)):
        r0, r1, c0, c1 = (int(v) for v in bounds[i])
        if r0 >= r1 or c0 >= c1:
            continue
        sub_r = (np.arange(r0 * s, r1 * s) + 0.5) / s
        sub_c = (np.arange(c0 * s, c1 * s) + 0.5) / s
        x = 0.5 * grid.length_m - sub_r[:, None] * res - boxes_local.center_m[i, 0]
        y = 0.5 * grid.length_m - sub_c[None, :] * res - boxes_local.center_m[i, 1]
        cy, sy = np.cos(boxes_local.yaw_rad[i]), np.sin(boxes_local.yaw_rad[i])
        along = cy * x + sy * y
        across = -sy * x + cy * y
        inside = (np.abs(along) <= 0.5 * boxes_local.length_m[i]) & (
            np.abs(across) <= 0.5 * boxes_local.width_m[i]
        )
        union[r0 * s : r1 * s, c0 * s : c1 * s] |= inside
        touched.append((r0, r1, c0, c1))
        counts = inside.reshape(r1 - r0, s, c1 - c0, s).sum(axis=(1, 3), dtype=np.int32)
        window_best = best[r0:r1, c0:c1]
        better = counts > window_best
        window_best[better] = counts[better]
        owner[r0:r1, c0:c1][better] = i
    # coverage only where a box was drawn (a full-grid reduction costs more than all boxes)
    coverage = np.zeros((h, w), np.float32)
    for r0, r1, c0, c1 in touched:
        block = union[r0 * s : r1 * s, c0 * s : c1 * s].reshape(r1 - r0, s, c1 - c0, s)
        coverage[r0:r1, c0:c1] = block.sum(axis=(1, 3), dtype=np.int32) / np.float32(s * s)
    return coverage, owner, best


def rasterize_footprints(
    boxes_local: FlatBoxes, grid: GridSpec, supersample: int, *, use_numba: bool = True
) -> Footprints:
    """Rasterise boxes given in the grid's local frame (x forward, y left, metres).

    Coverage is measured on a fixed ``supersample`` x ``supersample`` lattice of sub-cell
    centres: the coverage of a cell is the fraction of its sub-samples inside any box (so
    overlapping boxes are not counted twice), exact up to 1 / supersample**2. A cell's owner
    is the box with the most sub-samples inside it (the first such box on ties).
    """
    h, w = grid.shape
    s = int(supersample)
    bounds = _cell_bounds(boxes_local, grid)
    if use_numba:
        n = len(boxes_local)
        # np.cos/np.sin of each box's numpy scalar, as the twin computes them
        yaw = boxes_local.yaw_rad
        cos_yaw = np.array([np.cos(yaw[i]) for i in range(n)], np.float64)
        sin_yaw = np.array([np.sin(yaw[i]) for i in range(n)], np.float64)
        coverage = np.zeros((h, w), np.float32)
        owner = np.full((h, w), -1, dtype=np.int32)
        best = np.zeros((h, w), dtype=np.int32)
        _footprint_kernel(
            bounds,
            np.ascontiguousarray(boxes_local.center_m, np.float64).reshape(n, 2),
            cos_yaw,
            sin_yaw,
            np.ascontiguousarray(0.5 * boxes_local.length_m, np.float64).reshape(n),
            np.ascontiguousarray(0.5 * boxes_local.width_m, np.float64).reshape(n),
            0.5 * grid.length_m,
            float(grid.resolution_m),
            s,
            np.zeros((h * s, w * s), dtype=np.bool_),
            best,
            owner,
            coverage,
        )
    else:
        coverage, owner, best = _footprints_numpy(boxes_local, grid, s, bounds)
    return Footprints(
        coverage=coverage,
        owner=owner,
        owner_coverage=(best.astype(np.float32) / (s * s)),
    )
