"""Plain-numpy twins of the kernels of :mod:`dogm_pipeline.filter.refutation` (slow; for
parity tests). Each returns what its kernel writes into its outputs."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.filter.kernels_reference import counter_hash
from dogm_pipeline.filter.particle_filter import shift_grid
from dogm_pipeline.filter.rng import NORMAL_TABLE_SIZE


def _pool(fine: NDArray[np.int64], factor: int, how: str) -> NDArray[np.int64]:
    """(size, size) -> (cs, cs) sum or max over factor x factor blocks (edge padded 0)."""
    size = fine.shape[0]
    cs = -(-size // factor)
    pad = np.zeros((cs * factor, cs * factor), fine.dtype)
    pad[:size, :size] = fine
    blocks = pad.reshape(cs, factor, cs, factor)
    return blocks.sum(axis=(1, 3)) if how == "sum" else blocks.max(axis=(1, 3))


def measure_reference(
    z_occ: NDArray[np.float32],
    m_free_prev: NDArray[np.float32],
    size: int,
    factor: int,
    occ_threshold: float,
    free_threshold: float,
) -> tuple[NDArray[np.uint8], NDArray[np.int32], NDArray[np.uint8]]:
    """(cur (cs, cs) uint8, entered (cs, cs) int32, mask (size * size,) uint8)."""
    # compared in float64, like the kernel
    occ = np.asarray(z_occ, np.float64).reshape(size, size) >= occ_threshold
    ent = occ & (np.asarray(m_free_prev, np.float64).reshape(size, size) >= free_threshold)
    cur = _pool(occ.astype(np.int64), factor, "max").astype(np.uint8)
    entered = _pool(ent.astype(np.int64), factor, "sum").astype(np.int32)
    return cur, entered, occ.astype(np.uint8).reshape(-1)


def pool_reference_reference(
    mask: NDArray[np.uint8], dkx: int, dky: int, size: int, factor: int
) -> NDArray[np.uint8]:
    moved = shift_grid(np.asarray(mask, np.uint8).reshape(size, size), dkx, dky)
    return _pool(moved.astype(np.int64), factor, "max").astype(np.uint8)


def region_motion_reference(
    labels: NDArray[np.int32],
    nlab: int,
    ref: NDArray[np.uint8],
    entered: NDArray[np.int32],
    max_shift: int,
    border: int,
    min_cells: int,
    max_cells: int,
    min_gain: int,
    max_ratio: float,
    min_entered: int,
    min_shift2: float,
) -> tuple[NDArray[np.bool_], NDArray[np.int64], NDArray[np.int64]]:
    """(moved (nlab + 1,), best shift (nlab + 1, 2), mismatch at zero / best (nlab + 1, 2))."""
    h, w = labels.shape
    refi = np.asarray(ref, np.int64)
    moved = np.zeros(nlab + 1, bool)
    best = np.zeros((nlab + 1, 2), np.int64)
    mism = np.zeros((nlab + 1, 2), np.int64)
    for lab in range(1, nlab + 1):
        rr, cc = np.nonzero(labels == lab)
        n = rr.size
        if n < min_cells or n > max_cells:
            continue
        if int(entered[rr, cc].sum()) < min_entered:
            continue
        r0, r1, c0, c1 = rr.min() - 1, rr.max() + 1, cc.min() - 1, cc.max() + 1
        if r0 < border or c0 < border or r1 >= h - border or c1 >= w - border:
            continue
        scores = {}
        for dr in range(-max_shift, max_shift + 1):
            for dc in range(-max_shift, max_shift + 1):
                sr, sc = rr - dr, cc - dc
                ok = (sr >= 0) & (sr < h) & (sc >= 0) & (sc < w)
                hits = int(refi[sr[ok], sc[ok]].sum())
                a0, a1 = max(r0 - dr, 0), min(r1 - dr, h - 1)
                b0, b1 = max(c0 - dc, 0), min(c1 - dc, w - 1)
                pc = int(refi[a0 : a1 + 1, b0 : b1 + 1].sum()) if a0 <= a1 and b0 <= b1 else 0
                scores[(dr, dc)] = (n - hits) + (pc - hits)
        m0 = scores[(0, 0)]
        # the first minimum in row-major order; zero wins a tie with it
        bdr, bdc = min(scores, key=lambda s: (scores[s], s))
        mb = scores[(bdr, bdc)]
        if m0 <= mb:
            bdr, bdc, mb = 0, 0, m0
        best[lab] = (bdr, bdc)
        mism[lab] = (m0, mb)
        moved[lab] = (
            (bdr, bdc) != (0, 0)
            and bdr * bdr + bdc * bdc >= min_shift2
            and m0 - mb >= min_gain
            and mb <= max_ratio * m0
        )
    return moved, best, mism


def _seq_sum(a: NDArray[np.float32]) -> float:
    """Float64 sum in index order (the kernels' order; np.sum is pairwise)."""
    return float(np.cumsum(a.astype(np.float64))[-1]) if a.size else 0.0


def _drop_slow_reference(
    vx: NDArray[np.float32], vy: NDArray[np.float32], w: NDArray[np.float32], v_static: float,
    total: float,
) -> NDArray[np.float32]:  # fmt: skip
    fast = (vx.astype(np.float64) ** 2 + vy.astype(np.float64) ** 2) >= v_static * v_static
    wf = _seq_sum(w[fast])
    ws = _seq_sum(w[~fast])
    if wf <= 0.0 or ws <= 0.0:
        return w.copy()
    return np.where(fast, (w.astype(np.float64) * (total / wf)).astype(np.float32), 0.0).astype(
        np.float32
    )


def moved_cells_reference(
    labels: NDArray[np.int32], moved: NDArray[np.bool_], size: int, factor: int
) -> NDArray[np.int64]:
    """The kernel's cells, ascending (the kernel lists them coarse cell by coarse cell)."""
    rows = np.arange(size) // factor
    fine_labels = labels[rows[:, None], rows[None, :]].reshape(-1)
    return np.flatnonzero((fine_labels > 0) & moved[fine_labels]).astype(np.int64)


def refute_static_reference(
    cells: NDArray[np.int64],
    cell_start: NDArray[np.int32],
    svx: NDArray[np.float32],
    svy: NDArray[np.float32],
    sw: NDArray[np.float32],
    rho_p: NDArray[np.float32],
    born_start: NDArray[np.int32],
    bvx: NDArray[np.float32],
    bvy: NDArray[np.float32],
    bw: NDArray[np.float32],
    rho_b: NDArray[np.float32],
    v_static: float,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(persistent weights, new-born weights) after the refutation."""
    sw, bw = sw.copy(), bw.copy()
    for c in cells:
        lo, hi = cell_start[c], cell_start[c + 1]
        if hi > lo and rho_p[c] > 0.0:
            total = _seq_sum(sw[lo:hi])
            sw[lo:hi] = _drop_slow_reference(svx[lo:hi], svy[lo:hi], sw[lo:hi], v_static, total)
        blo, bhi = born_start[c], born_start[c + 1]
        if bhi > blo:
            bw[blo:bhi] = _drop_slow_reference(
                bvx[blo:bhi], bvy[blo:bhi], bw[blo:bhi], v_static, float(rho_b[c])
            )
    return sw, bw


def manoeuvre_noise_reference(
    cells: NDArray[np.int64],
    out_start: NDArray[np.int32],
    vx: NDArray[np.float32],
    vy: NDArray[np.float32],
    normals: NDArray[np.float32],
    key: np.uint64,
    vel_std: float,
    max_speed: float,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(vx, vy) after the extra velocity noise of the particles of moved regions."""
    vx, vy = vx.copy(), vy.copy()
    chosen = np.zeros(out_start.shape[0] - 1, bool)
    chosen[cells] = True
    k = np.flatnonzero(np.repeat(chosen, np.diff(out_start)))
    k = k[(vx[k] != 0) | (vy[k] != 0)]
    j = (counter_hash(key, k) & np.uint64(NORMAL_TABLE_SIZE - 1)).astype(np.int64)
    nvx = vx[k].astype(np.float64) + vel_std * normals[j].astype(np.float64)
    nvy = vy[k].astype(np.float64) + vel_std * normals[j + 1].astype(np.float64)
    sp2 = nvx * nvx + nvy * nvy
    s = np.where(sp2 > max_speed * max_speed, max_speed / np.sqrt(np.maximum(sp2, 1e-300)), 1.0)
    vx[k] = (nvx * s).astype(np.float32)
    vy[k] = (nvy * s).astype(np.float32)
    return vx, vy
