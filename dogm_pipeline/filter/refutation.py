"""Object-level refutation of static hypotheses (FilterConfig.static_refutation).

A cell-level filter cannot tell a moving object seen for the first time from a parked one:
the static hypotheses born at first sight hold the cells the object still covers for as
long as it takes to pass them, and the moving hypotheses there carry less mass
(docs/filter.md). The measurements can tell: a moving object's occupied
cells are a translated copy of an earlier measurement's, a parked car's are not.

Each cycle, on a coarse grid (``refutation_cell_m``, OR-pooled occupied measurement cells):

1. the connected regions (8-connected) of the current measurement are labelled;
2. each region is matched against a reference measurement (the newest one at least
   ``refutation_baseline_s`` old and at most ``refutation_max_age_s``, moved into the
   current grid) over integer shifts up to
   ``refutation_max_speed_mps`` x age; the mismatch of shift s counts the region's cells
   without a reference cell at (cell - s) plus the reference cells in the region's
   bounding box (grown by one cell, shifted by s) that no region cell matched;
3. a region is tested when it has ``refutation_min_cells`` to ``refutation_max_cells``
   coarse cells and at least ``refutation_min_entered_cells`` fine cells *entered*:
   measured occupied where the grid believed free space before this update (free mass
   >= ``refutation_free_mass``). A moving object enters free space at its front; the
   flicker of a LiDAR face, the ego-fixed sampling pattern along a wall and the windows
   of parallax between near and far objects move through occupied or unseen cells;
4. a tested region *moved* when its best shift is not zero, implies a speed of at least
   ``refutation_min_speed_mps`` (shift x cell / age: at 2 Hz one 0.2 m cell is 0.4 m/s, too
   slow to refute a 0.5 m/s threshold), lowers the zero shift's mismatch by at least
   ``refutation_min_gain_cells`` and to at most ``refutation_max_ratio`` of it (and, with
   the tolerance, by ``refutation_min_gain_fraction`` of its cells);
5. where the tolerance applies (2 Hz keyframes), regions up to ``2 x refutation_bridge_cells``
   coarse cells apart are matched again as one group, and a region that did not move alone
   moves with its group when the group moved and its own best shift passes every test of
   step 4 but the gain fraction (a vehicle seen in pieces; ``_adopt_moved_groups``);
6. in the fine cells of moved regions, the persistent and the new-born particles slower
   than ``dynamic_speed_mps`` (and, with ``refutation_velocity_gate`` and a reference old
   enough that the shift's resolution is finer than ``refutation_min_speed_mps``, those
   farther from the region's velocity, its best shift / age, than that resolution plus
   ``max_accel_mps2`` x age / 2) lose their weight to the others of the same cell (each
   cell keeps its persistent mass rho_p and its new-born mass rho_b); a cell without
   such particles keeps what it has.

A region whose extent stays put (a parked car, a wall) keeps zero as its best shift however
its cells flicker: shifting it uncovers its ends. A region touching the grid's border band
(where the reference has no cells) is not tested.
With 2 Hz keyframes the reference is the previous keyframe; the search radius of
``refutation_max_shift_cells`` (50 x 0.2 m in 0.5 s) reaches 20 m/s, searched in two levels
(the pooled grid first) above ``TWO_LEVEL_ABOVE`` cells.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.fusion import label_regions
from dogm_pipeline.filter.rng import _TABLE_MASK, _hash


@njit(parallel=True, cache=True)
def measure_kernel(  # type: ignore[no-untyped-def]
    z_occ, m_free_prev, size, factor, occ_threshold, free_threshold, cur, entered, mask,
):  # fmt: skip
    """One pass over the fine measurement (flat (size * size,) float32 grids): ``mask``
    (size * size,) uint8 1 where z_occ >= occ_threshold; on the coarse grid (fine cell
    (r, c) in coarse cell (r // factor, c // factor)) ``cur`` (cs, cs) uint8 1 where a
    fine cell is occupied and ``entered`` (cs, cs) int32 the occupied fine cells where
    the grid believed free space before this update (m_free_prev >= free_threshold):
    occupancy that came into free space."""
    cs = cur.shape[0]
    for rc in prange(cs):
        for cc in range(cs):
            cur[rc, cc] = 0
            entered[rc, cc] = 0
        for r in range(rc * factor, min((rc + 1) * factor, size)):
            base = r * size
            for c in range(size):
                k = base + c
                if z_occ[k] >= occ_threshold:
                    mask[k] = 1
                    cur[rc, c // factor] = 1
                    if m_free_prev[k] >= free_threshold:
                        entered[rc, c // factor] += 1
                else:
                    mask[k] = 0


@njit(parallel=True, cache=True)
def pool_reference_kernel(mask, dkx, dky, size, factor, out):  # type: ignore[no-untyped-def]
    """(cs, cs) uint8 ``out``: 1 where the reference ``mask`` (size, size) uint8, taken on
    a grid whose centre has since moved by (dkx, dky) cells, has an occupied fine cell in
    the coarse cell of the current grid (current fine (r, c) = reference (r - dkx,
    c - dky); cells that entered the grid since are empty)."""
    cs = out.shape[0]
    for rc in prange(cs):
        for cc in range(cs):
            out[rc, cc] = 0
        for r in range(rc * factor, min((rc + 1) * factor, size)):
            ro = r - dkx
            if ro < 0 or ro >= size:
                continue
            for c in range(max(0, dky), min(size, size + dky)):
                if mask[ro, c - dky]:
                    out[rc, c // factor] = 1


@njit(cache=True)
def _region_cells(labels, nlab):  # type: ignore[no-untyped-def]
    """Counting sort of the labelled cells: (start (nlab + 2,), cells (n,) flat indices in
    row-major order per label, bbox (nlab + 1, 4) r0, r1, c0, c1 inclusive)."""
    h, w = labels.shape
    count = np.zeros(nlab + 2, np.int64)
    bbox = np.empty((nlab + 1, 4), np.int64)
    for i in range(nlab + 1):
        bbox[i, 0] = h
        bbox[i, 1] = -1
        bbox[i, 2] = w
        bbox[i, 3] = -1
    for r in range(h):
        for c in range(w):
            lab = labels[r, c]
            if lab > 0:
                count[lab + 1] += 1
                bbox[lab, 0] = min(bbox[lab, 0], r)
                bbox[lab, 1] = max(bbox[lab, 1], r)
                bbox[lab, 2] = min(bbox[lab, 2], c)
                bbox[lab, 3] = max(bbox[lab, 3], c)
    start = np.cumsum(count)
    fill = start.copy()
    cells = np.empty(start[-1], np.int64)
    for r in range(h):
        for c in range(w):
            lab = labels[r, c]
            if lab > 0:
                cells[fill[lab]] = r * w + c
                fill[lab] += 1
    return start, cells, bbox


@njit(cache=True, inline="always")
def _box_sum(sat, r0, r1, c0, c1):  # type: ignore[no-untyped-def]
    """Sum of the grid over rows r0..r1, cols c0..c1 (inclusive, clipped) from its
    summed-area table ``sat`` (h + 1, w + 1)."""
    h = sat.shape[0] - 1
    w = sat.shape[1] - 1
    r0 = max(r0, 0)
    c0 = max(c0, 0)
    r1 = min(r1, h - 1)
    c1 = min(c1, w - 1)
    if r0 > r1 or c0 > c1:
        return 0
    return sat[r1 + 1, c1 + 1] - sat[r0, c1 + 1] - sat[r1 + 1, c0] + sat[r0, c0]


@njit(cache=True)
def _dilate3(grid):  # type: ignore[no-untyped-def]
    """(h, w) uint8: 1 where ``grid`` (h, w) uint8 has a 1 in the 3 x 3 neighbourhood."""
    h, w = grid.shape
    out = np.zeros((h, w), np.uint8)
    for r in range(h):
        for c in range(w):
            if grid[r, c]:
                for a in range(max(r - 1, 0), min(r + 2, h)):
                    for b in range(max(c - 1, 0), min(c + 2, w)):
                        out[a, b] = 1
    return out


#: a search radius above this many coarse cells is searched in two levels: over every shift
#: on the grid pooled by 2, then over the 5 x 5 shifts around the best of them
TWO_LEVEL_ABOVE = 8
#: a moved region's best shift is ambiguous when a shift more than this many cells (of the
#: search's grid) away from it lowers the zero shift's mismatch by at least
#: AMBIGUITY_FRACTION of what the best lowers it: an object seen as one long face matches
#: itself shifted along the face (the aperture problem), and such a shift gives no velocity
AMBIGUITY_CELLS = 2
AMBIGUITY_FRACTION = 0.5


@njit(cache=True)
def _sat(grid):  # type: ignore[no-untyped-def]
    """(h + 1, w + 1) int64 summed-area table of a (h, w) uint8 grid."""
    h, w = grid.shape
    sat = np.zeros((h + 1, w + 1), np.int64)
    for r in range(h):
        acc = 0
        for c in range(w):
            acc += grid[r, c]
            sat[r + 1, c + 1] = sat[r, c + 1] + acc
    return sat


@njit(cache=True)
def _pool2(grid):  # type: ignore[no-untyped-def]
    """(ceil(h / 2), ceil(w / 2)) uint8 OR-pool of a (h, w) uint8 grid."""
    h, w = grid.shape
    out = np.zeros(((h + 1) // 2, (w + 1) // 2), np.uint8)
    for r in range(h):
        for c in range(w):
            if grid[r, c]:
                out[r // 2, c // 2] = 1
    return out


@njit(cache=True)
def _still_occupied(labels, entered, ref, ref2, wanted):  # type: ignore[no-untyped-def]
    """The reference cells still occupied now: within one cell of a current cell that was
    occupied already (``labels`` > 0 and no ``entered`` cell: occupancy that appeared where
    the grid saw free space is something that moved in, such as the other faces of the
    same mover), on the grid of ``ref`` and on the grid pooled by 2 (``ref2``), uint8;
    (1, 1) zeros unless ``wanted``."""
    if not wanted:
        return np.zeros((1, 1), np.uint8), np.zeros((1, 1), np.uint8)
    h, w = labels.shape
    occupied = np.zeros((h, w), np.uint8)
    for r in range(h):
        for c in range(w):
            if labels[r, c] > 0 and entered[r, c] == 0:
                occupied[r, c] = 1
    return ref & _dilate3(occupied), ref2 & _dilate3(_pool2(occupied))


@njit(cache=True)
def _near_cells(mask, r0, c0, h, w, tolerance):  # type: ignore[no-untyped-def]
    """Flat indices (of an (h, w) grid) of the cells of a window of it within ``tolerance``
    (0 or 1) cells of a True cell of ``mask`` (the window's (mh, mw) bool, its top-left
    cell at (r0, c0); cells outside the grid are left out), in row-major order."""
    mh, mw = mask.shape
    out = np.empty(mh * mw, np.int64)
    n = 0
    for i in range(mh):
        r = r0 + i
        if r < 0 or r >= h:
            continue
        for j in range(mw):
            c = c0 + j
            if c < 0 or c >= w:
                continue
            hit = False
            for a in range(max(i - tolerance, 0), min(i + tolerance + 1, mh)):
                for b in range(max(j - tolerance, 0), min(j + tolerance + 1, mw)):
                    if mask[a, b]:
                        hit = True
            if hit:
                out[n] = r * w + c
                n += 1
    return out[:n]


@njit(cache=True, inline="always")
def _score(cells, near, ref, ref_near, sat, box, dr, dc, tolerance, still, sat_still, weight):  # type: ignore[no-untyped-def]
    """(tolerant, exact) mismatch of shift (dr, dc) for the region ``cells`` (flat, of the
    (h, w) grid of ``ref``), its ``near`` cells and its grown bounding box ``box`` (r0, r1,
    c0, c1): region cells without a reference cell near (cell - s), plus reference cells of
    the shifted box without a region cell near (cell + s), plus, for a shift other than
    zero, ``weight`` times the source cells still occupied: the cells of ``still``
    (reference cells occupied now, (h, w) uint8; ``sat_still`` its summed-area table) in
    the shifted box, less those among the ``near`` cells (the region's own place)."""
    h, w = ref.shape
    penalty = 0
    if weight > 0 and (dr != 0 or dc != 0):
        penalty = _box_sum(sat_still, box[0] - dr, box[1] - dr, box[2] - dc, box[3] - dc)
        # the region's own place lies in its box: only a shifted box that overlaps it holds any
        if abs(dr) <= box[1] - box[0] and abs(dc) <= box[3] - box[2]:
            for k in range(near.shape[0]):
                r = near[k] // w
                c = near[k] % w
                if box[0] - dr <= r <= box[1] - dr and box[2] - dc <= c <= box[3] - dc:
                    penalty -= still[r, c]
        penalty = int(weight * penalty)
    n = cells.shape[0]
    hits = 0
    exact = 0
    for k in range(n):
        rr = cells[k] // w - dr
        cc = cells[k] % w - dc
        if 0 <= rr < h and 0 <= cc < w:
            hits += ref_near[rr, cc]
            exact += ref[rr, cc]
    back = hits  # exact matching: the same cell pairs either way
    if tolerance > 0:
        back = 0
        for k in range(near.shape[0]):
            rr = near[k] // w - dr
            cc = near[k] % w - dc
            if 0 <= rr < h and 0 <= cc < w:
                back += ref[rr, cc]
    pc = _box_sum(sat, box[0] - dr, box[1] - dr, box[2] - dc, box[3] - dc)
    return (n - hits) + (pc - back) + penalty, (n - exact) + (pc - exact) + penalty


@njit(cache=True)
def _best_shift(
    cells,
    near,
    ref,
    ref_near,
    sat,
    box,
    lo_r,
    hi_r,
    lo_c,
    hi_c,
    tolerance,
    still,
    sat_still,
    weight,
):  # type: ignore[no-untyped-def]
    """(drow, dcol, tolerant, exact mismatch, lowest tolerant mismatch of the shifts more
    than AMBIGUITY_CELLS from the best (a large number when there is none)) over rows
    lo_r..hi_r, cols lo_c..hi_c: the best has the lowest tolerant mismatch, ties to the
    lower exact one, then to the first in row-major order."""
    nr = hi_r - lo_r + 1
    nc = hi_c - lo_c + 1
    scores = np.empty((nr, nc), np.int64)
    mb = 0
    eb = 0
    bdr = 0
    bdc = 0
    first = True
    for dr in range(lo_r, hi_r + 1):
        for dc in range(lo_c, hi_c + 1):
            m, e = _score(
                cells, near, ref, ref_near, sat, box, dr, dc, tolerance, still, sat_still, weight
            )
            scores[dr - lo_r, dc - lo_c] = m
            if first or m < mb or (m == mb and e < eb):
                mb = m
                eb = e
                bdr = dr
                bdc = dc
                first = False
    far = np.int64(2**62)
    for dr in range(lo_r, hi_r + 1):
        for dc in range(lo_c, hi_c + 1):
            if max(abs(dr - bdr), abs(dc - bdc)) > AMBIGUITY_CELLS:
                far = min(far, scores[dr - lo_r, dc - lo_c])
    return bdr, bdc, mb, eb, far


@njit(cache=True, inline="always")
def _shows_motion(dr, dc, m0, mb, min_shift2, min_gain, max_ratio):  # type: ignore[no-untyped-def]
    """Step 4's test of a region's best shift (dr, dc) with mismatches m0 at zero and mb at
    the shift: not zero, a speed that refutes the slow particles (squared length >=
    min_shift2), a gain m0 - mb >= min_gain and mb <= max_ratio x m0."""
    return (
        (dr != 0 or dc != 0)
        and dr * dr + dc * dc >= min_shift2
        and m0 - mb >= min_gain
        and mb <= max_ratio * m0
    )


@njit(parallel=True, cache=True)
def region_motion_kernel(  # type: ignore[no-untyped-def]
    labels, nlab, ref, entered, max_shift, border, min_cells, max_cells, min_gain, max_ratio,
    min_entered, min_shift2, tolerance, min_gain_fraction, source_weight=0.0,
):  # fmt: skip
    """Which labelled regions of the current coarse measurement moved since ``ref``.

    ``labels`` (h, w) int32 (0: background), ``ref`` (h, w) uint8 reference occupancy in
    the current grid; ``min_shift2``: the smallest squared length of a moved shift, in
    coarse cells. With ``tolerance`` 1 a cell matches a cell of the other mask within one
    coarse cell (its 3 x 3 neighbourhood), 0: only the same cell: the mismatch of shift s is
    the region cells without a reference cell near (cell - s) plus the reference cells of
    the shifted bounding box (grown by one cell) without a region cell near (cell + s).
    Shifts up to ``max_shift`` are searched; above TWO_LEVEL_ABOVE in two levels (every
    shift on the grid OR-pooled by 2, then the 5 x 5 shifts around twice the best of
    them). A moved region's best shift lowers the zero shift's mismatch by at least
    ``min_gain`` and at least ``min_gain_fraction`` times its cell count. Returns (moved
    (nlab + 1,) bool, shift (nlab + 1, 2) int64 best (drow, dcol), mismatch (nlab + 1, 2)
    int64 at zero / at the best shift, ambiguous (nlab + 1,) bool: see AMBIGUITY_FRACTION,
    judged on the pooled grid in a two-level search). Ties of the mismatch go to the lower exact
    (tolerance 0) mismatch, then to the first shift in row-major order of (drow, dcol);
    zero wins any tie with it.

    ``source_weight`` > 0 (with ``tolerance`` 1 only): a region that moved left the place it
    came from. The mismatch of a shift other than zero also counts, times the weight, the
    reference cells of the shifted box that are still occupied now (a current cell within
    one cell) outside the region's own place (its cells and those next to them): static
    clutter or structure that the region matches by chance (the tolerance and a wide search
    find such a match for almost any small region) is still where it was, a mover's old
    place is empty or hidden.
    """
    h, w = labels.shape
    start, cells, bbox = _region_cells(labels, nlab)
    ref_near = _dilate3(ref) if tolerance > 0 else ref
    sat = _sat(ref)
    two_level = max_shift > TWO_LEVEL_ABOVE
    ref2 = _pool2(ref)
    ref2_near = _dilate3(ref2) if tolerance > 0 else ref2
    sat2 = _sat(ref2)
    weight = source_weight if tolerance > 0 else 0.0
    still, still2 = _still_occupied(labels, entered, ref, ref2, weight > 0)
    sat_still = _sat(still)
    sat_still2 = _sat(still2)
    h2, w2 = ref2.shape
    moved = np.zeros(nlab + 1, np.bool_)
    best_shift = np.zeros((nlab + 1, 2), np.int64)
    mism = np.zeros((nlab + 1, 2), np.int64)
    ambiguous = np.zeros(nlab + 1, np.bool_)
    for lab in prange(1, nlab + 1):
        lo = start[lab]
        hi = start[lab + 1]
        n = hi - lo
        if n < min_cells or n > max_cells:
            continue
        ent = 0
        for k in range(lo, hi):
            ent += entered[cells[k] // w, cells[k] % w]
        if ent < min_entered:
            continue
        box = np.empty(4, np.int64)
        box[0] = bbox[lab, 0] - 1
        box[1] = bbox[lab, 1] + 1
        box[2] = bbox[lab, 2] - 1
        box[3] = bbox[lab, 3] + 1
        if box[0] < border or box[2] < border or box[1] >= h - border or box[3] >= w - border:
            continue
        region = cells[lo:hi]
        near = np.empty(0, np.int64)
        if tolerance > 0:  # the region's cells in its grown box, and those near them
            mask = np.zeros((box[1] - box[0] + 1, box[3] - box[2] + 1), np.bool_)
            for k in range(n):
                mask[region[k] // w - box[0], region[k] % w - box[2]] = True
            near = _near_cells(mask, box[0], box[2], h, w, tolerance)
        m0, e0 = _score(
            region, near, ref, ref_near, sat, box, 0, 0, tolerance, still, sat_still, weight
        )
        amb = False
        if two_level:
            # the region and its near cells on the grid pooled by 2, in the pooled
            # region's bounding box grown by one pooled cell
            box2 = np.empty(4, np.int64)
            box2[0] = (box[0] + 1) // 2 - 1
            box2[1] = (box[1] - 1) // 2 + 1
            box2[2] = (box[2] + 1) // 2 - 1
            box2[3] = (box[3] - 1) // 2 + 1
            mask2 = np.zeros((box2[1] - box2[0] + 1, box2[3] - box2[2] + 1), np.bool_)
            for k in range(n):
                mask2[region[k] // w // 2 - box2[0], region[k] % w // 2 - box2[2]] = True
            region2 = _near_cells(mask2, box2[0], box2[2], h2, w2, 0)
            near2 = np.empty(0, np.int64)
            if tolerance > 0:
                near2 = _near_cells(mask2, box2[0], box2[2], h2, w2, tolerance)
            s2 = -(-max_shift // 2)
            cdr, cdc, cb, _, cfar = _best_shift(
                region2, near2, ref2, ref2_near, sat2, box2, -s2, s2, -s2, s2, tolerance,
                still2, sat_still2, weight,
            )  # fmt: skip
            c0, _ = _score(
                region2, near2, ref2, ref2_near, sat2, box2, 0, 0, tolerance, still2,
                sat_still2, weight,
            )  # fmt: skip
            amb = cfar - cb < AMBIGUITY_FRACTION * (c0 - cb)
            lo_r = max(2 * cdr - 2, -max_shift)
            hi_r = min(2 * cdr + 2, max_shift)
            lo_c = max(2 * cdc - 2, -max_shift)
            hi_c = min(2 * cdc + 2, max_shift)
        else:
            lo_r = -max_shift
            hi_r = max_shift
            lo_c = -max_shift
            hi_c = max_shift
        bdr, bdc, mb, eb, far = _best_shift(
            region, near, ref, ref_near, sat, box, lo_r, hi_r, lo_c, hi_c, tolerance, still,
            sat_still, weight,
        )  # fmt: skip
        if not two_level:
            amb = far - mb < AMBIGUITY_FRACTION * (m0 - mb)
        # zero wins a tie with the best shift
        if m0 < mb or (m0 == mb and e0 <= eb):
            mb = m0
            bdr = 0
            bdc = 0
        best_shift[lab, 0] = bdr
        best_shift[lab, 1] = bdc
        mism[lab, 0] = m0
        mism[lab, 1] = mb
        if _shows_motion(
            bdr, bdc, m0, mb, min_shift2, max(min_gain, min_gain_fraction * n), max_ratio
        ):
            moved[lab] = True
            ambiguous[lab] = amb
    return moved, best_shift, mism, ambiguous


@njit(cache=True)
def shows_motion_each(shift, mism, min_shift2, min_gain, max_ratio):  # type: ignore[no-untyped-def]
    """:func:`_shows_motion` of every region ((n + 1, 2) best shifts and mismatches at zero /
    at the best, as region_motion_kernel returns them): (n + 1,) bool, index 0 False."""
    out = np.zeros(shift.shape[0], np.bool_)
    for lab in range(1, shift.shape[0]):
        out[lab] = _shows_motion(
            shift[lab, 0], shift[lab, 1], mism[lab, 0], mism[lab, 1], min_shift2, min_gain,
            max_ratio,
        )  # fmt: skip
    return out


@njit(cache=True, inline="always")
def _consistent(vx, vy, v2, gx, gy, r2):  # type: ignore[no-untyped-def]
    """A particle with velocity (vx, vy) agrees with a region's motion: at least sqrt(v2)
    fast and, with r2 > 0, within sqrt(r2) of the region's velocity (gx, gy)."""
    fast = vx * vx + vy * vy >= v2
    if r2 <= 0.0:
        return fast
    dx = vx - gx
    dy = vy - gy
    return fast and dx * dx + dy * dy <= r2


@njit(cache=True, inline="always")
def _drop_slow(lo, hi, vx, vy, w, v2, total, gx, gy, r2):  # type: ignore[no-untyped-def]
    """Zero the weights of particles lo..hi that disagree with the region's motion (slower
    than sqrt(v2), or, with r2 > 0, farther than sqrt(r2) from its velocity (gx, gy): when
    none within it is fast, the speed alone decides) and scale the others so the weights sum
    to ``total`` (< 0: to their present sum, taken in index order); returns the kept
    particles' weight before scaling (nothing changes when it is 0 or none is dropped)."""
    present = 0.0
    kept_gated = 0.0
    kept_fast = 0.0
    for k in range(lo, hi):
        wk = float(w[k])
        a = float(vx[k])
        b = float(vy[k])
        present += wk
        if _consistent(a, b, v2, gx, gy, r2):
            kept_gated += wk
        if a * a + b * b >= v2:
            kept_fast += wk
    gate = r2 if kept_gated > 0.0 else 0.0
    kept = kept_gated if kept_gated > 0.0 else kept_fast
    if kept <= 0.0 or kept >= present:
        return kept
    s = (present if total < 0.0 else total) / kept
    for k in range(lo, hi):
        if _consistent(float(vx[k]), float(vy[k]), v2, gx, gy, gate):
            w[k] = np.float32(float(w[k]) * s)
        else:
            w[k] = np.float32(0.0)
    return kept


@njit(cache=True)
def moved_cells_kernel(labels, moved, size, factor):  # type: ignore[no-untyped-def]
    """(n,) int64 flat indices of the fine cells whose coarse cell belongs to a moved
    region (``labels`` (cs, cs) int32 of the coarse grid, ``moved`` (nlab + 1,) bool; fine
    cell (r, c) lies in coarse cell (r // factor, c // factor)), coarse cell by coarse
    cell in row-major order. Only the coarse grid is scanned."""
    cs = labels.shape[0]
    n = 0
    for rc in range(cs):
        for cc in range(cs):
            lab = labels[rc, cc]
            if lab > 0 and moved[lab]:
                n += (min((rc + 1) * factor, size) - rc * factor) * (
                    min((cc + 1) * factor, size) - cc * factor
                )
    out = np.empty(n, np.int64)
    i = 0
    for rc in range(cs):
        for cc in range(cs):
            lab = labels[rc, cc]
            if lab > 0 and moved[lab]:
                for r in range(rc * factor, min((rc + 1) * factor, size)):
                    for c in range(cc * factor, min((cc + 1) * factor, size)):
                        out[i] = r * size + c
                        i += 1
    return out


@njit(parallel=True, cache=True)
def refute_static_kernel(  # type: ignore[no-untyped-def]
    cells, cell_start, svx, svy, sw, rho_p, born_start, bvx, bvy, bw, rho_b, v_static,
    cell_vx, cell_vy, gate_mps,
):  # fmt: skip
    """In the fine ``cells`` of moved regions (:func:`moved_cells_kernel`), move the weight
    of the particles that disagree with the region's motion to those that agree, for the
    persistent particles (their weights keep their sum, which the update's ratio scales to
    rho_p) and the new-born ones (scaled to sum to rho_b). A particle agrees when it is at
    least ``v_static`` fast and, with ``gate_mps`` > 0, within ``gate_mps`` of the region's
    velocity (``cell_vx``, ``cell_vy`` (n,) float32 per cell, world m/s, from its best
    shift; NaN: no gate, an ambiguous shift); a cell without such a particle falls back to
    the speed alone, one without a fast particle is left as is. Dropped particles get
    weight 0; weights change in place."""
    v2 = v_static * v_static
    r2 = gate_mps * gate_mps if gate_mps > 0.0 else 0.0
    for i in prange(cells.shape[0]):
        c = cells[i]
        gx = float(cell_vx[i])
        gy = float(cell_vy[i])
        lo = cell_start[c]
        hi = cell_start[c + 1]
        if hi > lo and rho_p[c] > 0.0:
            _drop_slow(lo, hi, svx, svy, sw, v2, -1.0, gx, gy, r2)  # keeps their sum
        blo = born_start[c]
        bhi = born_start[c + 1]
        if bhi > blo:
            _drop_slow(blo, bhi, bvx, bvy, bw, v2, float(rho_b[c]), gx, gy, r2)


@njit(parallel=True, cache=True)
def manoeuvre_noise_kernel(  # type: ignore[no-untyped-def]
    cells, out_start, vx, vy, normals, key, vel_std, max_speed,
):  # fmt: skip
    """Extra velocity noise ``vel_std`` * N(0, 1) per axis on the resampled particles
    (cell order, ``out_start``) of the fine ``cells`` of moved regions; particles with
    exactly zero velocity (static hypotheses) are left alone, speeds clamped to
    ``max_speed``. The normals are read from the table at an offset hashed from
    (key, particle)."""
    vmax2 = max_speed * max_speed
    for i in prange(cells.shape[0]):
        c = cells[i]
        for k in range(out_start[c], out_start[c + 1]):
            ovx = vx[k]
            ovy = vy[k]
            if ovx == 0.0 and ovy == 0.0:
                continue
            j = _hash(key, k) & _TABLE_MASK
            nvx = float(ovx) + vel_std * float(normals[j])
            nvy = float(ovy) + vel_std * float(normals[j + np.uint64(1)])
            sp2 = nvx * nvx + nvy * nvy
            if sp2 > vmax2:
                sc = max_speed / math.sqrt(sp2)
                nvx *= sc
                nvy *= sc
            vx[k] = np.float32(nvx)
            vy[k] = np.float32(nvy)


def bridged_regions(cur: NDArray[np.uint8], bridge_cells: int) -> tuple[NDArray[np.int32], int]:
    """Labels (int32, 0: background) of the occupied cells of ``cur`` (h, w) uint8, 8-connected
    after a dilation by ``bridge_cells`` (cells up to 2 x bridge_cells apart join one region;
    the labels stay on the occupied cells), and their number."""
    if bridge_cells <= 0:
        return label_regions(cur)
    grown = cur
    for _ in range(bridge_cells):
        grown = _dilate3(grown)
    labels, n = label_regions(grown)
    labels *= cur.astype(bool)
    return labels, n


def coarse_factor(resolution_m: float, cell_m: float) -> int:
    """Fine cells per coarse cell side: round(cell_m / resolution_m), at least 1."""
    return max(1, int(round(cell_m / resolution_m)))


def max_shift_cells(age_s: float, max_speed_mps: float, cell_m: float, cap: int) -> int:
    """Search radius in coarse cells for a reference ``age_s`` old."""
    return int(min(cap, max(1, math.ceil(max_speed_mps * age_s / cell_m))))


class StaticRefuter:
    """The refutation's state (FilterConfig.static_refutation): a short history of
    occupied measurement masks, each with the lattice offset (kx, ky) of the grid it was
    taken on, and the last cycle's result and diagnostics."""

    def __init__(self, config: FilterConfig) -> None:
        self.config = config
        self.size = config.size_cells
        self.factor = coarse_factor(config.resolution_m, config.refutation_cell_m)
        self.coarse_m = self.factor * config.resolution_m
        self.coarse_size = -(-self.size // self.factor)
        self.baseline_us = int(round(config.refutation_baseline_s * 1e6))
        self.max_age_us = int(round(config.refutation_max_age_s * 1e6))
        #: (timestamp_us, kx, ky, (H, W) uint8 occupied mask), oldest first
        self.history: list[tuple[int, int, int, NDArray[np.uint8]]] = []
        cs = self.coarse_size
        #: last cycle: coarse labels (cs, cs) int32, moved (nlab + 1,) bool, best shifts
        #: (nlab + 1, 2), mismatches at zero / best (nlab + 1, 2), entered cells (cs, cs)
        self.labels = np.zeros((cs, cs), np.int32)
        self.moved_regions = np.zeros(1, np.bool_)
        self.best_shift = np.zeros((1, 2), np.int64)
        self.mismatch = np.zeros((1, 2), np.int64)
        self.ambiguous = np.zeros(1, np.bool_)
        self.entered = np.zeros((cs, cs), np.int32)
        #: flat indices of the fine cells of the moved regions, their region's velocity
        #: (n,) float32 world m/s from its best shift, and the velocity gate (m/s, 0: off)
        self.cells = np.zeros(0, np.int64)
        self.cell_vx = np.zeros(0, np.float32)
        self.cell_vy = np.zeros(0, np.float32)
        self.gate_mps = 0.0
        #: regions labelled / found moved in the last cycle
        self.regions = 0
        self.moved = 0
        #: the matching tolerance (coarse cells) of the last cycle
        self.tolerance = 0

    def reference(self, timestamp_us: int) -> int | None:
        """Index of the reference mask: the newest at least the baseline old, else the
        oldest (None without history)."""
        best = None
        for i, (t, _, _, _) in enumerate(self.history):
            if timestamp_us - t >= self.baseline_us:
                best = i
        if best is None and self.history:
            best = 0
        return best

    def _adopt_moved_groups(
        self,
        cur: NDArray[np.uint8],
        motion: Callable[[NDArray[np.int32], int], tuple[NDArray[Any], ...]],
        min_shift: float,
    ) -> None:
        """Where the gain fraction applies: the regions bridged into groups
        (refutation_bridge_cells) are tested as groups too, and a region that did not move
        alone moves with its group when the group moved and the region's own best shift
        passes every test but the fraction (not zero, fast enough, the gain and the ratio).
        A vehicle broken into pieces shows its motion as a whole; a piece shows a fraction
        of it, less than its share of the cells when it is a side sliding along itself. A
        parked car beside a mover keeps its own best shift, zero, and stays."""
        cfg = self.config
        # every test but the fraction (the kernel's own test with the fraction's term dropped)
        candidate = ~self.moved_regions & shows_motion_each(
            self.best_shift, self.mismatch, float(min_shift * min_shift),
            float(cfg.refutation_min_gain_cells), float(cfg.refutation_max_ratio),
        )  # fmt: skip
        if not candidate.any():
            return
        groups, n_groups = bridged_regions(cur, cfg.refutation_bridge_cells)
        occupied = cur.reshape(-1) > 0
        group_of = np.zeros(self.regions + 1, np.int64)
        group_of[self.labels.reshape(-1)[occupied]] = groups.reshape(-1)[occupied]
        # a group of one region is that region: same cells, same test, same failure
        members = np.bincount(group_of[1:], minlength=n_groups + 1)
        candidate &= members[group_of] >= 2
        if not candidate.any():
            return
        moved_g, shift_g, _, ambiguous_g = motion(groups, n_groups)
        adopt = candidate & moved_g[group_of]
        if adopt.any():
            g = group_of[adopt]
            self.moved_regions = self.moved_regions | adopt
            self.best_shift[adopt] = shift_g[g]
            self.ambiguous[adopt] = ambiguous_g[g]

    def find(
        self,
        z_occ: NDArray[np.float32],
        m_free_prev: NDArray[np.float32],
        timestamp_us: int,
        kx: int,
        ky: int,
    ) -> bool:
        """Find the regions of the measurement ``z_occ`` (flat, current grid) that moved
        since the reference (True when any did; :attr:`labels`, :attr:`moved_regions`,
        their fine cells :attr:`cells`)
        and add it to the history (entries older than the reference are dropped).
        ``m_free_prev``: the grid's free mass before this update, on the current grid;
        (kx, ky): the current grid's lattice offset."""
        cfg = self.config
        size, f, cs = self.size, self.factor, self.coarse_size
        self.regions = self.moved = 0
        self.cells = np.zeros(0, np.int64)
        self.cell_vx = np.zeros(0, np.float32)
        self.cell_vy = np.zeros(0, np.float32)
        self.gate_mps = 0.0
        self.labels.fill(0)
        self.moved_regions = np.zeros(1, np.bool_)
        self.best_shift = np.zeros((1, 2), np.int64)
        self.mismatch = np.zeros((1, 2), np.int64)
        self.ambiguous = np.zeros(1, np.bool_)
        cur = np.empty((cs, cs), np.uint8)
        mask = np.empty((size, size), np.uint8)
        measure_kernel(
            z_occ, m_free_prev, size, f, float(cfg.refutation_occupied_mass),
            float(cfg.refutation_free_mass), cur, self.entered, mask.reshape(-1),
        )  # fmt: skip
        # entries too old to match against go first; then the reference among the rest
        self.history = [h for h in self.history if timestamp_us - h[0] <= self.max_age_us]
        i = self.reference(timestamp_us)
        if i is not None:
            t_ref, kx_ref, ky_ref, mask_ref = self.history[i]
            del self.history[:i]
            dkx, dky = kx - kx_ref, ky - ky_ref
            age_s = (timestamp_us - t_ref) * 1e-6
            ref = np.empty((cs, cs), np.uint8)
            pool_reference_kernel(mask_ref, dkx, dky, size, f, ref)
            self.labels, self.regions = label_regions(cur)
            shift = max_shift_cells(
                age_s, cfg.refutation_max_speed_mps, self.coarse_m, cfg.refutation_max_shift_cells
            )
            # the reference has no cells in the band that entered the grid since
            border = shift + 1 + -(-max(abs(dkx), abs(dky)) // f)
            min_shift = cfg.refutation_min_speed_mps * age_s / self.coarse_m
            # the tolerance (and the gain it needs) only where the slowest motion to see
            # moves the region past it: with an old reference (2 Hz keyframes), not between
            # 20 Hz sweeps, where it would swallow a slow object's displacement
            tol = (
                cfg.refutation_tolerance_cells
                if min_shift > 2 * cfg.refutation_tolerance_cells
                else 0
            )
            self.tolerance = tol

            def motion(labels: NDArray[np.int32], n: int) -> tuple[NDArray[Any], ...]:
                return region_motion_kernel(  # type: ignore[no-any-return]
                    labels, n, ref, self.entered, shift, border,
                    cfg.refutation_min_cells, cfg.refutation_max_cells,
                    cfg.refutation_min_gain_cells, float(cfg.refutation_max_ratio),
                    cfg.refutation_min_entered_cells, float(min_shift * min_shift), tol,
                    float(cfg.refutation_min_gain_fraction) if tol else 0.0,
                    float(cfg.refutation_source_weight),
                )  # fmt: skip

            self.moved_regions, self.best_shift, self.mismatch, self.ambiguous = motion(
                self.labels, self.regions
            )
            if tol and cfg.refutation_bridge_cells > 0:
                self._adopt_moved_groups(cur, motion, min_shift)
            self.moved = int(self.moved_regions.sum())
            if self.moved:
                self.cells = moved_cells_kernel(self.labels, self.moved_regions, size, f)
                # each moved cell's region velocity from its best shift (rows grow along
                # -x, cols along -y), and how far a particle may be from it: the shift's
                # resolution plus the change an acceleration brings over the age
                region = self.labels[self.cells // size // f, self.cells % size // f]
                shift = self.best_shift[region].astype(np.float64)
                # an ambiguous shift gives no velocity: NaN turns the cells' gate off
                amb = self.ambiguous[region]
                vx = np.where(amb, np.nan, -shift[:, 0] * self.coarse_m / age_s)
                vy = np.where(amb, np.nan, -shift[:, 1] * self.coarse_m / age_s)
                self.cell_vx = vx.astype(np.float32)
                self.cell_vy = vy.astype(np.float32)
                # the gate only where the shift resolves velocity at least as finely as
                # the slowest motion the test reports (min_shift >= tol + 1 cells: 2 Hz
                # keyframes). Between 20 Hz sweeps one coarse cell is 4 m/s: a gate that
                # wide around a static region's spurious one-cell shift hands its weight
                # to particles at ~4 m/s, and where the region is not measured again the
                # memory holds them dynamic
                if cfg.refutation_velocity_gate and min_shift >= tol + 1:
                    self.gate_mps = (tol + 1) * self.coarse_m / age_s + (
                        0.5 * cfg.max_accel_mps2 * age_s
                    )
        self.history.append((int(timestamp_us), int(kx), int(ky), mask))
        return self.moved > 0
