"""Box footprints rasterised with sub-cell coverage on any grid (CONVENTIONS.md §4)."""

from __future__ import annotations

from dataclasses import dataclass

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


def rasterize_footprints(boxes_local: FlatBoxes, grid: GridSpec, supersample: int) -> Footprints:
    """Rasterise boxes given in the grid's local frame (x forward, y left, metres).

    Coverage is measured on a fixed ``supersample`` x ``supersample`` lattice of sub-cell
    centres: the coverage of a cell is the fraction of its sub-samples inside any box (so
    overlapping boxes are not counted twice), exact up to 1 / supersample**2.
    """
    h, w = grid.shape
    s = supersample
    union = np.zeros((h * s, w * s), dtype=bool)
    best = np.zeros((h, w), dtype=np.int32)
    owner = np.full((h, w), -1, dtype=np.int32)
    corners_px = grid.local_to_pixel(boxes_local.corners()) if len(boxes_local) else None
    res = grid.resolution_m
    touched: list[tuple[int, int, int, int]] = []
    for i in range(len(boxes_local)):
        assert corners_px is not None
        rc = corners_px[i]
        r0 = max(int(np.floor(rc[:, 0].min())), 0)
        r1 = min(int(np.ceil(rc[:, 0].max())), h)
        c0 = max(int(np.floor(rc[:, 1].min())), 0)
        c1 = min(int(np.ceil(rc[:, 1].max())), w)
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
    return Footprints(
        coverage=coverage,
        owner=owner,
        owner_coverage=(best.astype(np.float32) / (s * s)),
    )
