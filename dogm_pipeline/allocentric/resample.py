"""Move a DOGM grid (or any probability grid) into another frame and resolution
(CONVENTIONS.md §2).

Each target cell is supersampled with a fixed ``S`` x ``S`` lattice of points; every point
takes the source cell it falls in (outside the source grid: unknown = 1). Probabilities are
the mean over the points (an area average, exact up to the lattice step), velocities the
occupancy-weighted mean ``sum(p_occ v) / sum(p_occ)`` with ``p_occ = static + dynamic``, then
rotated by the yaw difference of the two grids. Vectors of both grids are in their own grid
channels (col, row).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.geometry import FlatPose, GridSpec

#: Source state channel order (the filter's): free, static, dynamic, unknown.
FREE, STATIC, DYNAMIC, UNKNOWN = 0, 1, 2, 3


def source_pixel_from_target_pixel(
    source: GridSpec, world_from_source: FlatPose, target: GridSpec, world_from_target: FlatPose
) -> NDArray[np.float64]:
    """(3, 3) float64 affine map of continuous (row, col) pixels of ``target`` to ``source``."""

    def local_from_pixel(g: GridSpec) -> NDArray[np.float64]:
        half, res = 0.5 * g.length_m, g.resolution_m
        # x = half - row * res, y = half - col * res
        return np.array([[-res, 0.0, half], [0.0, -res, half], [0.0, 0.0, 1.0]])

    def pixel_from_local(g: GridSpec) -> NDArray[np.float64]:
        half, res = 0.5 * g.length_m, g.resolution_m
        return np.array(
            [[-1.0 / res, 0.0, half / res], [0.0, -1.0 / res, half / res], [0.0, 0.0, 1.0]]
        )

    source_from_world = _se2_inverse(world_from_source.matrix())
    source_from_target = source_from_world @ world_from_target.matrix()
    return pixel_from_local(source) @ source_from_target @ local_from_pixel(target)


def _se2_inverse(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of a (3, 3) SE(2) matrix (exact, no general matrix inversion)."""
    out = np.eye(3)
    out[:2, :2] = m[:2, :2].T
    out[:2, 2] = -m[:2, :2].T @ m[:2, 2]
    return out


def vector_rotation(
    world_from_source: FlatPose, world_from_target: FlatPose
) -> NDArray[np.float64]:
    """(2, 2) float64 map of source grid channels (col, row) to target grid channels."""
    a = world_from_source.yaw_rad - world_from_target.yaw_rad
    c, s = math.cos(a), math.sin(a)
    swap = np.array([[0.0, -1.0], [-1.0, 0.0]])  # channels <-> local (vx, vy), its own inverse
    return swap @ np.array([[c, -s], [s, c]]) @ swap


@numba.njit(cache=True, parallel=True, fastmath=False)
def _resample_kernel(
    states: np.ndarray,
    velocity: np.ndarray,
    m: np.ndarray,
    samples: int,
    out_states: np.ndarray,
    out_velocity: np.ndarray,
) -> None:  # pragma: no cover - compiled
    hs, ws = states.shape[1], states.shape[2]
    h, w = out_states.shape[1], out_states.shape[2]
    inv_n = 1.0 / (samples * samples)
    for r in numba.prange(h):
        for c in range(w):
            acc0 = 0.0
            acc1 = 0.0
            acc2 = 0.0
            acc3 = 0.0
            occ = 0.0
            vu = 0.0
            vv = 0.0
            for i in range(samples):
                tr = r + (i + 0.5) / samples
                for j in range(samples):
                    tc = c + (j + 0.5) / samples
                    sr = m[0, 0] * tr + m[0, 1] * tc + m[0, 2]
                    sc = m[1, 0] * tr + m[1, 1] * tc + m[1, 2]
                    ir = int(math.floor(sr))
                    ic = int(math.floor(sc))
                    if ir < 0 or ir >= hs or ic < 0 or ic >= ws:
                        acc3 += 1.0
                        continue
                    p_static = states[1, ir, ic]
                    p_dynamic = states[2, ir, ic]
                    acc0 += states[0, ir, ic]
                    acc1 += p_static
                    acc2 += p_dynamic
                    acc3 += states[3, ir, ic]
                    p_occ = p_static + p_dynamic
                    occ += p_occ
                    vu += p_occ * velocity[0, ir, ic]
                    vv += p_occ * velocity[1, ir, ic]
            out_states[0, r, c] = acc0 * inv_n
            out_states[1, r, c] = acc1 * inv_n
            out_states[2, r, c] = acc2 * inv_n
            out_states[3, r, c] = acc3 * inv_n
            if occ > 0.0:
                out_velocity[0, r, c] = vu / occ
                out_velocity[1, r, c] = vv / occ
            else:
                out_velocity[0, r, c] = 0.0
                out_velocity[1, r, c] = 0.0


def _resample_numpy(
    states: NDArray[np.float32],
    velocity: NDArray[np.float32],
    m: NDArray[np.float64],
    samples: int,
    out_shape: tuple[int, int],
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Plain-numpy twin of :func:`_resample_kernel` (same sampling, same sums)."""
    h, w = out_shape
    hs, ws = states.shape[1:]
    offs = (np.arange(samples) + 0.5) / samples
    tr = (np.arange(h)[:, None] + offs[None, :]).reshape(h, 1, samples, 1)
    tc = (np.arange(w)[:, None] + offs[None, :]).reshape(1, w, 1, samples)
    sr = m[0, 0] * tr + m[0, 1] * tc + m[0, 2]
    sc = m[1, 0] * tr + m[1, 1] * tc + m[1, 2]
    ir = np.floor(sr).astype(np.int64)
    ic = np.floor(sc).astype(np.int64)
    inside = (ir >= 0) & (ir < hs) & (ic >= 0) & (ic < ws)
    irc, icc = np.clip(ir, 0, hs - 1), np.clip(ic, 0, ws - 1)
    st = states[:, irc, icc].astype(np.float64) * inside
    st[UNKNOWN] += ~inside
    n = samples * samples
    out_states = st.sum(axis=(3, 4)) / n
    p_occ = st[STATIC] + st[DYNAMIC]
    vel = velocity[:, irc, icc].astype(np.float64) * p_occ
    occ = p_occ.sum(axis=(2, 3))
    vsum = vel.sum(axis=(3, 4))
    out_vel = np.where(occ > 0, vsum / np.where(occ > 0, occ, 1.0), 0.0)
    return out_states.astype(np.float32), out_vel.astype(np.float32)


def resample_dogm(
    states: NDArray[np.float32],
    velocity: NDArray[np.float32],
    source: GridSpec,
    world_from_source: FlatPose,
    target: GridSpec,
    world_from_target: FlatPose,
    *,
    samples_per_side: int = 3,
    use_numba: bool = True,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Move DOGM states and velocities of a source grid onto a target grid.

    Args:
        states: (4, Hs, Ws) float32 free, static, dynamic, unknown.
        velocity: (2, Hs, Ws) float32 m/s, world-referenced, source grid channels (col, row).
        source, world_from_source: the source grid and its centre's world pose.
        target, world_from_target: the target grid and its centre's world pose.
        samples_per_side: lattice points per target cell side (3 suits 0.1 m -> 0.25 m).

    Returns:
        (4, H, W) float32 states (cells outside the source: unknown 1) and (2, H, W) float32
        velocity in m/s, target grid channels (col, row).
    """
    if states.shape != (4, *source.shape) or velocity.shape != (2, *source.shape):
        raise ValueError(
            f"states (4, H, W) and velocity (2, H, W) must match the source grid {source.shape}, "
            f"got {states.shape} and {velocity.shape}"
        )
    if samples_per_side < 1:
        raise ValueError(f"samples_per_side must be >= 1, got {samples_per_side}")
    m = source_pixel_from_target_pixel(source, world_from_source, target, world_from_target)
    if use_numba:
        out_s = np.empty((4, *target.shape), np.float32)
        out_v = np.empty((2, *target.shape), np.float32)
        _resample_kernel(
            np.ascontiguousarray(states, np.float32),
            np.ascontiguousarray(velocity, np.float32),
            np.ascontiguousarray(m, np.float64),
            int(samples_per_side),
            out_s,
            out_v,
        )
    else:
        out_s, out_v = _resample_numpy(
            np.asarray(states, np.float32),
            np.asarray(velocity, np.float32),
            m,
            samples_per_side,
            target.shape,
        )
    rot = vector_rotation(world_from_source, world_from_target)
    out_v = np.einsum("ij,jhw->ihw", rot, out_v).astype(np.float32)
    return out_s, out_v


@numba.njit(cache=True, parallel=True, fastmath=False)
def _resample_scalar_kernel(
    values: np.ndarray, m: np.ndarray, samples: int, outside: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    hs, ws = values.shape
    h, w = out.shape
    inv_n = 1.0 / (samples * samples)
    for r in numba.prange(h):
        for c in range(w):
            acc = 0.0
            for i in range(samples):
                tr = r + (i + 0.5) / samples
                for j in range(samples):
                    tc = c + (j + 0.5) / samples
                    sr = m[0, 0] * tr + m[0, 1] * tc + m[0, 2]
                    sc = m[1, 0] * tr + m[1, 1] * tc + m[1, 2]
                    ir = int(math.floor(sr))
                    ic = int(math.floor(sc))
                    if ir < 0 or ir >= hs or ic < 0 or ic >= ws:
                        acc += outside
                    else:
                        acc += values[ir, ic]
            out[r, c] = acc * inv_n


def _resample_scalar_numpy(
    values: NDArray[np.float32],
    m: NDArray[np.float64],
    samples: int,
    outside: float,
    out_shape: tuple[int, int],
) -> NDArray[np.float32]:
    """Plain-numpy twin of :func:`_resample_scalar_kernel` (same sampling, same sums)."""
    h, w = out_shape
    hs, ws = values.shape
    offs = (np.arange(samples) + 0.5) / samples
    tr = (np.arange(h)[:, None] + offs[None, :]).reshape(h, 1, samples, 1)
    tc = (np.arange(w)[:, None] + offs[None, :]).reshape(1, w, 1, samples)
    ir = np.floor(m[0, 0] * tr + m[0, 1] * tc + m[0, 2]).astype(np.int64)
    ic = np.floor(m[1, 0] * tr + m[1, 1] * tc + m[1, 2]).astype(np.int64)
    inside = (ir >= 0) & (ir < hs) & (ic >= 0) & (ic < ws)
    v = values[np.clip(ir, 0, hs - 1), np.clip(ic, 0, ws - 1)].astype(np.float64)
    v = np.where(inside, v, outside)
    return (v.sum(axis=(2, 3)) / (samples * samples)).astype(np.float32)


def resample_probability(
    values: NDArray[np.float32],
    source: GridSpec,
    world_from_source: FlatPose,
    target: GridSpec,
    world_from_target: FlatPose,
    *,
    samples_per_side: int = 3,
    outside: float = 0.0,
    use_numba: bool = True,
) -> NDArray[np.float32]:
    """Move one probability grid (e.g. a keyframe's camera semantics) onto a target grid by
    the area average of :func:`resample_dogm`.

    Args:
        values: (Hs, Ws) float32 probabilities on ``source``.
        source, world_from_source: the source grid and its centre's world pose.
        target, world_from_target: the target grid and its centre's world pose.
        samples_per_side: lattice points per target cell side.
        outside: the value of lattice points outside the source grid.

    Returns:
        (H, W) float32 on the target grid.
    """
    if values.shape != source.shape:
        raise ValueError(f"values must match the source grid {source.shape}, got {values.shape}")
    if samples_per_side < 1:
        raise ValueError(f"samples_per_side must be >= 1, got {samples_per_side}")
    m = source_pixel_from_target_pixel(source, world_from_source, target, world_from_target)
    if not use_numba:
        return _resample_scalar_numpy(
            np.asarray(values, np.float32), m, samples_per_side, outside, target.shape
        )
    out = np.empty(target.shape, np.float32)
    _resample_scalar_kernel(
        np.ascontiguousarray(values, np.float32),
        np.ascontiguousarray(m, np.float64),
        int(samples_per_side),
        float(outside),
        out,
    )
    return out
