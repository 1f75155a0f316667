"""Rigid velocity fusion of the DOGM output: one velocity per connected dynamic region.

Why: with an occupancy-only likelihood each cell's particles only learn the velocity
component across the object face they sit on. A face parallel to the motion says nothing
about the speed along it (the aperture problem), a face across it nothing about the side
motion; inside a footprint a wrong velocity survives until it has drifted by the object's
extent. The cell means are therefore biased in the unobservable direction, and the bias is
coherent along a face (averaging the cells does not remove it).

What: the cells of one rigid object share its velocity. Dynamic cells (P_D > P_S, occupied,
velocity-valid) are grouped into 8-connected regions (after bridging gaps of
``bridge_cells``); each region's velocity is the information-weighted mean of its cells,

    v = (sum_c w_c S_c^-1)^-1 sum_c w_c S_c^-1 mu_c,   S_c = Sigma_c + floor * I,

with mu_c, Sigma_c the mean and covariance of the cell's particles and w_c its occupied mass.
A face cell's covariance is long in the direction its face cannot observe, so each face
contributes only what it measured: the weighted product of the cells' Gaussians under a
common translation. Static-dominated, free, unknown and velocity-invalid cells keep their own
velocity. The particles are not changed: this is an output stage.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

_EIGHT = np.ones((3, 3), dtype=bool)


def label_regions(mask: NDArray[np.bool_] | NDArray[np.uint8]) -> tuple[NDArray[np.int32], int]:
    """8-connected labels (int32, 0: background, regions 1..n) of a 2-D mask, and n."""
    labels, n = ndimage.label(mask, structure=_EIGHT)
    return labels.astype(np.int32, copy=False), int(n)


def dynamic_regions(
    states: NDArray[np.float32],
    velocity_valid: NDArray[np.bool_],
    bridge_cells: int,
    velocity: NDArray[np.float32] | None = None,
    velocity_cov: NDArray[np.float32] | None = None,
) -> tuple[NDArray[np.int32], int]:
    """Label the dynamic cells: (H, W) int32, 0 for cells outside every region, regions
    1..n 8-connected after dilating by ``bridge_cells`` (the labels stay on dynamic cells).

    Args:
        states: (4, H, W) float32 free, static, dynamic, unknown.
        velocity_valid: (H, W) bool, the cell has >= 2 persistent particles.
        bridge_cells: dynamic cells up to 2 * bridge_cells cells apart join one region.
        velocity, velocity_cov: when given, cells where either is not finite are left out.
    """
    dyn = (states[2] > states[1]) & ((states[1] + states[2]) >= 0.5) & velocity_valid
    # a non-finite cell would spoil its whole region (checked on the dynamic cells only)
    cells = np.flatnonzero(dyn)
    finite = np.ones(cells.size, dtype=bool)
    for grid in (velocity, velocity_cov):
        if grid is not None:
            finite &= np.isfinite(grid.reshape(grid.shape[0], -1)[:, cells]).all(axis=0)
    dyn.reshape(-1)[cells[~finite]] = False
    labels = np.zeros(dyn.shape, np.int32)
    rows = np.flatnonzero(dyn.any(axis=1))
    if rows.size == 0:
        return labels, 0
    cols = np.flatnonzero(dyn.any(axis=0))
    # label inside the dynamic cells' bounding box (plus the bridge): a few % of the grid
    pad = bridge_cells + 1
    r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, dyn.shape[0])
    c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, dyn.shape[1])
    box = dyn[r0:r1, c0:c1]
    grown = box
    if bridge_cells:
        # the dilation by bridge_cells 8-steps (a (2b+1)^2 square around each dynamic cell),
        # written at the dynamic cells only: they are few, the box is most of the grid
        grown = box.copy()
        rr, cc = np.nonzero(box)
        h, w = box.shape
        for dr in range(-bridge_cells, bridge_cells + 1):
            for dc in range(-bridge_cells, bridge_cells + 1):
                grown[np.clip(rr + dr, 0, h - 1), np.clip(cc + dc, 0, w - 1)] = True
    boxed, n = label_regions(grown)
    labels[r0:r1, c0:c1] = np.where(box, boxed, 0)
    return labels, n


def fuse_rigid_velocity(
    states: NDArray[np.float32],
    velocity: NDArray[np.float32],
    velocity_cov: NDArray[np.float32],
    velocity_valid: NDArray[np.bool_],
    *,
    cov_floor_mps2: float,
    bridge_cells: int,
) -> NDArray[np.float32]:
    """Velocity with each dynamic region's cells set to the region's fused velocity.

    Args:
        states: (4, H, W) float32 free, static, dynamic, unknown.
        velocity: (2, H, W) float32 cell means, m/s, grid channels (along col, along row).
        velocity_cov: (3, H, W) float32 (var_u, var_v, cov_uv) of the cells, (m/s)^2.
        velocity_valid: (H, W) bool.
        cov_floor_mps2: added to both variances before inverting (cells whose particles
            collapsed to one velocity would otherwise take all the weight).
        bridge_cells: see :func:`dynamic_regions`.

    Returns:
        (2, H, W) float32, m/s, grid channels; a new array.
    """
    labels, n = dynamic_regions(states, velocity_valid, bridge_cells, velocity, velocity_cov)
    out = np.array(velocity, dtype=np.float32, order="C", copy=True)  # writes go via reshape
    if n == 0:
        return out
    flat = labels.ravel()
    cells_in = np.flatnonzero(flat)
    idx = flat[cells_in]

    def at(grid: NDArray[np.float32]) -> NDArray[np.float64]:
        return grid.ravel()[cells_in].astype(np.float64)

    w = at(states[1]) + at(states[2])
    a = at(velocity_cov[0]) + cov_floor_mps2
    b = at(velocity_cov[1]) + cov_floor_mps2
    c = at(velocity_cov[2])
    # > 0 for a covariance plus the floor; float32 rounding of a rank-1 covariance can
    # still leave a cell with det <= 0, which then contributes nothing
    det = a * b - c * c
    good = det > 0
    wd = np.where(good, w, 0.0) / np.where(good, det, 1.0)
    i00, i11, i01 = wd * b, wd * a, -wd * c  # w * S^-1
    u = at(velocity[0])
    v = at(velocity[1])

    def total(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.bincount(idx, weights=x, minlength=n + 1).astype(np.float64)

    s00, s11, s01 = total(i00), total(i11), total(i01)
    r0, r1 = total(i00 * u + i01 * v), total(i01 * u + i11 * v)
    sdet = s00 * s11 - s01 * s01
    keep = sdet > 0  # a region of degenerate cells only keeps its cells' own velocities
    safe = np.where(keep, sdet, 1.0)
    fu = (s11 * r0 - s01 * r1) / safe
    fv = (s00 * r1 - s01 * r0) / safe
    cells = cells_in[keep[idx]]
    ids = flat[cells]
    flat_out = out.reshape(2, -1)
    flat_out[0, cells] = fu[ids]
    flat_out[1, cells] = fv[ids]
    return out
