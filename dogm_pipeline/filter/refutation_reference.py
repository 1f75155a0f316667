"""Plain-numpy twins of the kernels of :mod:`dogm_pipeline.filter.refutation` (slow; for
parity tests). Each returns what its kernel writes into its outputs."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.filter.kernels_reference import counter_hash
from dogm_pipeline.filter.particle_filter import shift_grid
from dogm_pipeline.filter.refutation import AMBIGUITY_CELLS, AMBIGUITY_FRACTION, TWO_LEVEL_ABOVE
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


def _dilate3_reference(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(h, w) bool: True where ``mask`` has a True in the 3 x 3 neighbourhood."""
    h, w = mask.shape
    pad = np.zeros((h + 2, w + 2), bool)
    pad[1:-1, 1:-1] = mask
    return np.logical_or.reduce(
        [pad[1 + a : 1 + a + h, 1 + b : 1 + b + w] for a in (-1, 0, 1) for b in (-1, 0, 1)]
    )


def _pool2_reference(grid: NDArray[np.int64]) -> NDArray[np.int64]:
    h, w = grid.shape
    pad = np.zeros((h + h % 2, w + w % 2), np.int64)
    pad[:h, :w] = grid
    return pad.reshape(pad.shape[0] // 2, 2, pad.shape[1] // 2, 2).max(axis=(1, 3))


def _score_reference(
    rr: NDArray[np.int64], cc: NDArray[np.int64], nr_: NDArray[np.int64], nc_: NDArray[np.int64],
    refi: NDArray[np.int64], near_ref: NDArray[np.int64], box: tuple[int, int, int, int],
    dr: int, dc: int, still: NDArray[np.bool_] | None = None, weight: float = 0.0,
) -> tuple[int, int]:  # fmt: skip
    """(tolerant, exact) mismatch of shift (dr, dc); see the kernel's _score."""
    h, w = refi.shape
    penalty = 0
    if weight > 0 and (dr, dc) != (0, 0) and still is not None:
        r0, r1, c0, c1 = box
        window = np.zeros((h, w), bool)
        window[max(r0 - dr, 0) : max(r1 - dr + 1, 0), max(c0 - dc, 0) : max(c1 - dc + 1, 0)] = True
        own = np.zeros((h, w), bool)
        own[nr_, nc_] = True
        penalty = int(weight * int((window & still & ~own).sum()))
    sr, sc = rr - dr, cc - dc
    ok = (sr >= 0) & (sr < h) & (sc >= 0) & (sc < w)
    hits = int(near_ref[sr[ok], sc[ok]].sum())
    exact = int(refi[sr[ok], sc[ok]].sum())
    br, bc = nr_ - dr, nc_ - dc
    ok = (br >= 0) & (br < h) & (bc >= 0) & (bc < w)
    back = int(refi[br[ok], bc[ok]].sum())
    r0, r1, c0, c1 = box
    a0, a1 = max(r0 - dr, 0), min(r1 - dr, h - 1)
    b0, b1 = max(c0 - dc, 0), min(c1 - dc, w - 1)
    pc = int(refi[a0 : a1 + 1, b0 : b1 + 1].sum()) if a0 <= a1 and b0 <= b1 else 0
    n = rr.size
    return (n - hits) + (pc - back) + penalty, (n - exact) + (pc - exact) + penalty


def _best_reference(score, rows: range, cols: range) -> tuple[int, int, tuple[int, int], int]:  # type: ignore[no-untyped-def]
    """The shift with the lowest (tolerant, exact) mismatch, first in row-major order, and
    the lowest tolerant mismatch more than AMBIGUITY_CELLS from it."""
    scores = {(dr, dc): score(dr, dc) for dr in rows for dc in cols}
    bdr, bdc = min(scores, key=lambda s: (scores[s], s))
    far = [
        v[0] for (r, c), v in scores.items() if max(abs(r - bdr), abs(c - bdc)) > AMBIGUITY_CELLS
    ]
    return bdr, bdc, scores[(bdr, bdc)], min(far) if far else 2**62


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
    tolerance: int,
    min_gain_fraction: float,
    source_weight: float = 0.0,
) -> tuple[NDArray[np.bool_], NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """(moved (nlab + 1,), best shift (nlab + 1, 2), mismatch at zero / best (nlab + 1, 2),
    ambiguous (nlab + 1,))."""
    h, w = labels.shape
    weight = source_weight if tolerance else 0.0
    # reference cells still occupied now (a current cell within one cell), both levels
    settled = (labels > 0) & (entered == 0)  # occupied already, not moved in
    still = (np.asarray(ref) > 0) & _dilate3_reference(settled)
    occupied2 = _pool2_reference(settled.astype(np.int64)) > 0
    still2 = (_pool2_reference(np.asarray(ref, np.int64)) > 0) & _dilate3_reference(occupied2)
    refi = np.asarray(ref, np.int64)
    near_ref = _dilate3_reference(refi > 0).astype(np.int64) if tolerance else refi
    ref2 = _pool2_reference(refi)
    near_ref2 = _dilate3_reference(ref2 > 0).astype(np.int64) if tolerance else ref2
    moved = np.zeros(nlab + 1, bool)
    best = np.zeros((nlab + 1, 2), np.int64)
    mism = np.zeros((nlab + 1, 2), np.int64)
    ambiguous = np.zeros(nlab + 1, bool)
    for lab in range(1, nlab + 1):
        region = labels == lab
        rr, cc = np.nonzero(region)
        n = rr.size
        if n < min_cells or n > max_cells:
            continue
        if int(entered[rr, cc].sum()) < min_entered:
            continue
        box = (int(rr.min()) - 1, int(rr.max()) + 1, int(cc.min()) - 1, int(cc.max()) + 1)
        if box[0] < border or box[2] < border or box[1] >= h - border or box[3] >= w - border:
            continue
        nr_, nc_ = np.nonzero(_dilate3_reference(region)) if tolerance else (rr, cc)

        def score(dr: int, dc: int) -> tuple[int, int]:
            return _score_reference(rr, cc, nr_, nc_, refi, near_ref, box, dr, dc, still, weight)  # noqa: B023

        key0 = score(0, 0)
        rows = cols = range(-max_shift, max_shift + 1)
        if max_shift > TWO_LEVEL_ABOVE:
            region2 = np.zeros(ref2.shape, bool)
            region2[rr // 2, cc // 2] = True
            r2, c2 = np.nonzero(region2)
            box2 = (
                (box[0] + 1) // 2 - 1, (box[1] - 1) // 2 + 1,
                (box[2] + 1) // 2 - 1, (box[3] - 1) // 2 + 1,
            )  # fmt: skip
            n2r, n2c = np.nonzero(_dilate3_reference(region2)) if tolerance else (r2, c2)

            level2 = (r2, c2, n2r, n2c, ref2, near_ref2, box2)

            def score2(dr: int, dc: int) -> tuple[int, int]:
                return _score_reference(*level2, dr, dc, still2, weight)  # noqa: B023

            s2 = -(-max_shift // 2)
            cdr, cdc, ckey, cfar = _best_reference(score2, range(-s2, s2 + 1), range(-s2, s2 + 1))
            amb = cfar - ckey[0] < AMBIGUITY_FRACTION * (score2(0, 0)[0] - ckey[0])
            rows = range(max(2 * cdr - 2, -max_shift), min(2 * cdr + 2, max_shift) + 1)
            cols = range(max(2 * cdc - 2, -max_shift), min(2 * cdc + 2, max_shift) + 1)
        bdr, bdc, keyb, far = _best_reference(score, rows, cols)
        if max_shift <= TWO_LEVEL_ABOVE:
            amb = far - keyb[0] < AMBIGUITY_FRACTION * (key0[0] - keyb[0])
        # zero wins a tie with the best shift
        if key0 <= keyb:
            bdr, bdc, keyb = 0, 0, key0
        m0, mb = key0[0], keyb[0]
        best[lab] = (bdr, bdc)
        mism[lab] = (m0, mb)
        moved[lab] = (
            (bdr, bdc) != (0, 0)
            and bdr * bdr + bdc * bdc >= min_shift2
            and m0 - mb >= max(min_gain, min_gain_fraction * n)
            and mb <= max_ratio * m0
        )
        ambiguous[lab] = moved[lab] and amb
    return moved, best, mism, ambiguous


def _seq_sum(a: NDArray[np.float32]) -> float:
    """Float64 sum in index order (the kernels' order; np.sum is pairwise)."""
    return float(np.cumsum(a.astype(np.float64))[-1]) if a.size else 0.0


def _drop_slow_reference(
    vx: NDArray[np.float32], vy: NDArray[np.float32], w: NDArray[np.float32], v_static: float,
    total: float, gx: float = 0.0, gy: float = 0.0, gate: float = 0.0,
) -> NDArray[np.float32]:  # fmt: skip
    a, b = vx.astype(np.float64), vy.astype(np.float64)
    fast = (a**2 + b**2) >= v_static * v_static
    near = fast & (((a - gx) ** 2 + (b - gy) ** 2) <= gate * gate) if gate > 0 else fast
    keep = near if _seq_sum(w[near]) > 0.0 else fast
    wk = _seq_sum(w[keep])
    if wk <= 0.0 or keep.all():
        return w.copy()
    return np.where(keep, (w.astype(np.float64) * (total / wk)).astype(np.float32), 0.0).astype(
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
    cell_vx: NDArray[np.float32] | None = None,
    cell_vy: NDArray[np.float32] | None = None,
    gate_mps: float = 0.0,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(persistent weights, new-born weights) after the refutation."""
    sw, bw = sw.copy(), bw.copy()
    for i, c in enumerate(cells):
        g = (0.0, 0.0, 0.0)
        if cell_vx is not None and cell_vy is not None:
            g = (float(cell_vx[i]), float(cell_vy[i]), gate_mps)
        lo, hi = cell_start[c], cell_start[c + 1]
        if hi > lo and rho_p[c] > 0.0:
            total = _seq_sum(sw[lo:hi])
            sw[lo:hi] = _drop_slow_reference(svx[lo:hi], svy[lo:hi], sw[lo:hi], v_static, total, *g)
        blo, bhi = born_start[c], born_start[c + 1]
        if bhi > blo:
            bw[blo:bhi] = _drop_slow_reference(
                bvx[blo:bhi], bvy[blo:bhi], bw[blo:bhi], v_static, float(rho_b[c]), *g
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
