"""Object-level refutation of static hypotheses (filter/refutation.py): kernel twins and
parity, the motion test's behaviour, weight bookkeeping, and its place in the cycle."""

from __future__ import annotations

import numpy as np
import pytest

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.filter import FilterConfig, ParticleFilter
from dogm_pipeline.filter import refutation as R
from dogm_pipeline.filter import refutation_reference as RR
from dogm_pipeline.filter.perfect_sensor import perfect_measurement

#: region_motion_kernel arguments after (labels, n, ref, entered): max_shift, border,
#: min_cells, max_cells, min_gain, max_ratio, min_entered, min_shift2, tolerance,
#: min_gain_fraction
MOTION_ARGS = (4, 1, 6, 4000, 6, 0.4, 4, 0.0, 0, 0.0)


def _motion(cur: np.ndarray, ref: np.ndarray, entered: np.ndarray | None = None, args=MOTION_ARGS):  # type: ignore[no-untyped-def]
    labels, n = R.label_regions(cur.astype(np.uint8))
    ent = np.full(cur.shape, 4, np.int32) if entered is None else entered
    out = R.region_motion_kernel(labels, n, ref.astype(np.uint8), ent, *args)
    ref_out = RR.region_motion_reference(labels, n, ref.astype(np.uint8), ent, *args)
    for a, b in zip(out, ref_out, strict=True):
        np.testing.assert_array_equal(a, b)
    return labels, n, out[:3]


def _rect(shape, r0, r1, c0, c1):  # type: ignore[no-untyped-def]
    g = np.zeros(shape, np.uint8)
    g[r0:r1, c0:c1] = 1
    return g


@pytest.mark.parametrize("tol", [0, 1])
def test_translated_box_moved_with_its_shift(tol):
    ref = _rect((60, 60), 20, 30, 20, 25)
    cur = _rect((60, 60), 22, 32, 23, 28)  # moved by (+2, +3)
    _, n, (moved, best, mism) = _motion(cur, ref, args=(*MOTION_ARGS[:-2], tol, 0.0))
    assert n == 1 and moved[1]
    assert tuple(best[1]) == (2, 3) and mism[1, 1] == 0 and mism[1, 0] > 0


@pytest.mark.parametrize("tol", [0, 1])
def test_unmoved_box_and_flicker_do_not_move(tol):
    args = (*MOTION_ARGS[:-2], tol, 0.0)
    ref = _rect((60, 60), 20, 30, 20, 25)
    _, _, (moved, best, _) = _motion(ref.copy(), ref, args=args)
    assert not moved[1] and tuple(best[1]) == (0, 0)
    # edge flicker: cells of the outline toggled at random
    for seed in range(5):
        rng = np.random.default_rng(seed)
        cur = ref.copy()
        edge = np.argwhere(ref.astype(bool) & ~np.pad(ref[1:-1, 1:-1].astype(bool), 1))
        drop = edge[rng.random(len(edge)) < 0.3]
        cur[drop[:, 0], drop[:, 1]] = 0
        _, _, (moved, _, _) = _motion(cur, ref, args=args)
        assert not moved[1:].any(), seed


@pytest.mark.parametrize("tol", [0, 1])
def test_flickering_wall_with_fixed_ends_does_not_move(tol):
    # a wall whose visible extent stays put while its cells flicker (sampling): shifts
    # along it uncover its ends, so zero stays the best shift
    for seed in range(5):
        rng = np.random.default_rng(seed)
        ref = _rect((80, 80), 10, 12, 5, 75) & (rng.random((80, 80)) < 0.8)
        cur = _rect((80, 80), 10, 12, 5, 75) & (rng.random((80, 80)) < 0.8)
        _, n, (moved, _, _) = _motion(cur, ref, args=(4, 0, 6, 4000, 6, 0.4, 4, 0.0, tol, 0.0))
        assert not moved[1:].any(), seed


def test_regions_need_entered_cells_size_and_room_from_the_border():
    ref = _rect((60, 60), 20, 30, 20, 25)
    cur = _rect((60, 60), 22, 32, 23, 28)
    no_entry = np.zeros((60, 60), np.int32)
    _, _, (moved, _, _) = _motion(cur, ref, entered=no_entry)
    assert not moved[1]
    small = (4, 1, 60, 4000, 6, 0.4, 4, 0.0, 0, 0.0)  # needs 60 cells, the box has 50
    _, _, (moved, _, _) = _motion(cur, ref, args=small)
    assert not moved[1]
    wide_border = (4, 30, 6, 4000, 6, 0.4, 4, 0.0, 0, 0.0)
    _, _, (moved, _, _) = _motion(cur, ref, args=wide_border)
    assert not moved[1]


@pytest.mark.parametrize("tol", [0, 1])
def test_a_shift_too_short_for_the_speed_threshold_does_not_move(tol):
    # min_shift2 = 6.25: at 2 Hz and 0.2 m cells a 1 m/s minimum speed is 2.5 cells
    ref = _rect((60, 60), 20, 30, 20, 25)
    args = (4, 1, 6, 4000, 3, 0.4, 4, 6.25, tol, 0.0)
    _, _, (moved, best, _) = _motion(_rect((60, 60), 21, 31, 20, 25), ref, args=args)
    assert tuple(best[1]) == (1, 0) and not moved[1]
    _, _, (moved, best, _) = _motion(_rect((60, 60), 22, 32, 22, 27), ref, args=args)
    assert tuple(best[1]) == (2, 2) and moved[1]  # 8 >= 6.25


def _thin_l(shape, r, c, length, offset, extra):  # type: ignore[no-untyped-def]
    """A one-cell-wide L: a long diagonal side drawn ``offset`` rows off its line (plus the
    cells of the other line where ``extra`` says so) and a short front: two scans sample a
    face at different places."""
    g = np.zeros(shape, np.uint8)
    for i in range(length):
        g[r - i + offset, c + i] = 1
        if extra[i]:
            g[r - i + 1 - offset, c + i] = 1
    for j in range(1, 14):  # the front, 2.8 m at 0.2 m cells
        g[r - length + 1 + j, c + length - 1 + j] = 1
    return g


def test_tolerance_matches_a_thin_face_sampled_differently():
    # a bus-like L moved by (-5, +5) along its long side; the two scans sample the side on
    # neighbouring lines: exact matching leaves most of it unmatched at the true shift
    rng = np.random.default_rng(4)
    ref = _thin_l((100, 100), 70, 15, 40, 0, rng.random(40) < 0.3)
    cur = _thin_l((100, 100), 65, 20, 40, 1, rng.random(40) < 0.3)
    args = (8, 1, 6, 4000, 6, 0.4, 4, 0.0)
    _, n0, (moved0, _, mism0) = _motion(cur, ref, args=(*args, 0, 0.0))
    _, n1, (moved1, best1, mism1) = _motion(cur, ref, args=(*args, 1, 0.4))
    assert n0 == n1 == 1
    assert not moved0[1] and mism0[1, 1] > 0.4 * mism0[1, 0]
    assert moved1[1] and abs(best1[1, 0] + 5) <= 1 and abs(best1[1, 1] - 5) <= 1
    assert mism1[1, 1] < 0.2 * mism1[1, 0]


def test_with_tolerance_a_small_region_must_explain_enough_of_its_cells():
    # a parked car's outline that matches itself at zero but for a newly seen part (6 cells
    # beyond the tolerance), beside an identical car 8 rows away: that shift fits perfectly
    # by chance, but its gain is far below 0.4 of the region's cells
    def car(r):  # type: ignore[no-untyped-def]
        return _rect((60, 60), r, r + 3, 20, 30) | _rect((60, 60), r + 3, r + 6, 24, 27)

    cur = car(20)
    ref = _rect((60, 60), 20, 23, 20, 30) | car(28)
    args = (8, 1, 6, 4000, 1, 0.4, 0, 0.0, 1)
    _, n, (moved, best, mism) = _motion(cur, ref, args=(*args, 0.0))
    _, _, (moved_frac, _, _) = _motion(cur, ref, args=(*args, 0.4))
    assert n == 1 and tuple(best[1]) == (-8, 0) and tuple(mism[1]) == (6, 0)
    assert moved[1] and not moved_frac[1]


def test_separate_regions_are_judged_apart():
    ref = _rect((80, 80), 10, 20, 10, 15) | _rect((80, 80), 50, 60, 50, 55)
    cur = _rect((80, 80), 13, 23, 10, 15) | _rect((80, 80), 50, 60, 50, 55)
    labels, n, (moved, _, _) = _motion(cur, ref)
    assert n == 2
    assert moved[labels[15, 12]] and not moved[labels[55, 52]]


def test_measure_and_pool_reference_kernels_match_twins():
    rng = np.random.default_rng(3)
    for size, factor in ((40, 2), (41, 2), (30, 3), (20, 1)):
        z = (rng.random(size * size) * (rng.random(size * size) < 0.2)).astype(np.float32)
        mf = rng.random(size * size).astype(np.float32)
        cs = -(-size // factor)
        cur = np.empty((cs, cs), np.uint8)
        ent = np.empty((cs, cs), np.int32)
        mask = np.empty(size * size, np.uint8)
        R.measure_kernel(z, mf, size, factor, 0.5, 0.6, cur, ent, mask)
        c2, e2, m2 = RR.measure_reference(z, mf, size, factor, 0.5, 0.6)
        np.testing.assert_array_equal(cur, c2)
        np.testing.assert_array_equal(ent, e2)
        np.testing.assert_array_equal(mask, m2)
        m2d = mask.reshape(size, size)
        for dkx, dky in ((0, 0), (3, -2), (-5, 7), (size, 0), (-1, -size - 1)):
            out = np.empty((cs, cs), np.uint8)
            R.pool_reference_kernel(m2d, dkx, dky, size, factor, out)
            np.testing.assert_array_equal(
                out, RR.pool_reference_reference(m2d, dkx, dky, size, factor)
            )


def test_region_motion_kernel_matches_twin_on_random_scenes():
    rng = np.random.default_rng(7)
    for _ in range(4):
        ref = (rng.random((50, 50)) < 0.08).astype(np.uint8)
        for _ in range(6):
            r, c = rng.integers(5, 40, 2)
            ref[r : r + rng.integers(2, 8), c : c + rng.integers(2, 8)] = 1
        cur = np.roll(ref, (1, 2), axis=(0, 1)) | (rng.random((50, 50)) < 0.03)
        ent = rng.integers(0, 3, (50, 50)).astype(np.int32)
        for tol in (0, 1):
            for weight in (0.0, 1.0, 2.5):
                args = (3, 2, 3, 200, 3, 0.6, 2, 2.0, tol, 0.3 * tol, weight)
                _motion(cur, ref, entered=ent, args=args)
                # and in two levels (a search radius above TWO_LEVEL_ABOVE)
                _motion(cur, ref, entered=ent, args=(12, *args[1:]))


#: MOTION_ARGS with the tolerance, a 10-cell search (two levels) and a source weight
def _source_args(weight: float) -> tuple:  # type: ignore[type-arg]
    return (10, *MOTION_ARGS[1:-2], 1, 0.0, weight)


def test_source_weight_keeps_a_mover_whose_old_place_is_empty():
    ref = _rect((60, 60), 20, 25, 10, 17)
    cur = _rect((60, 60), 20, 25, 19, 26)  # moved 9 cols; its old place is empty now
    ent = cur.astype(np.int32) * 4
    for weight in (0.0, 1.0):
        labels, _, (moved, best, _) = _motion(cur, ref, entered=ent, args=_source_args(weight))
        assert moved[labels[22, 22]] and tuple(best[labels[22, 22]]) == (0, 9), weight


def test_source_weight_refutes_a_match_with_clutter_that_is_still_there():
    # static clutter C (in both scans, settled: nothing entered) and new occupancy R of the
    # same shape beside it (entered: e.g. structure seen for the first time from a new
    # place). Without the source weight R "moved" from C; C is still there, so it did not.
    clutter = _rect((60, 60), 20, 25, 10, 17)
    new = _rect((60, 60), 20, 25, 19, 26)
    ref, cur = clutter, clutter | new
    ent = new.astype(np.int32) * 4
    labels, _, (moved, best, _) = _motion(cur, ref, entered=ent, args=_source_args(0.0))
    assert moved[labels[22, 22]] and tuple(best[labels[22, 22]]) == (0, 9)
    labels, _, (moved, _, mism) = _motion(cur, ref, entered=ent, args=_source_args(1.0))
    assert not moved.any()
    # the same clutter, now itself moved in (entered): it no longer counts as still there
    ent_all = cur.astype(np.int32) * 4
    labels, _, (moved, _, _) = _motion(cur, ref, entered=ent_all, args=_source_args(1.0))
    assert moved[labels[22, 22]]


def test_source_weight_ignores_the_other_faces_of_the_same_mover():
    # an L seen as two faces (separate regions) moved 4 rows: the new top face lies next to
    # where the side face was, but it moved in (entered), so the side face still moved
    top = _rect((60, 60), 20, 22, 10, 21)
    side = _rect((60, 60), 23, 31, 21, 23)
    ref = top | side
    cur = np.roll(ref, 4, axis=0)
    ent = cur.astype(np.int32) * 4
    labels, n, (moved, best, _) = _motion(cur, ref, entered=ent, args=_source_args(1.0))
    assert n == 2 and moved[1:].all()
    assert {tuple(b) for b in best[1:]} == {(4, 0)}


def test_two_level_search_finds_a_fast_box_and_matches_twin():
    # a box that moved 20 rows and -14 cols (20 m/s at 2 Hz and 0.2 m cells) and one that
    # stood still; searched in two levels (max_shift 25 > TWO_LEVEL_ABOVE)
    ref = _rect((120, 120), 30, 38, 40, 45) | _rect((120, 120), 80, 86, 80, 92)
    cur = _rect((120, 120), 50, 58, 26, 31) | _rect((120, 120), 80, 86, 80, 92)
    for tol in (0, 1):
        labels, n, (moved, best, mism) = _motion(
            cur, ref, args=(25, 1, 6, 4000, 6, 0.4, 0, 0.0, tol, 0.4 * tol)
        )
        fast, still = labels[54, 28], labels[83, 85]
        assert moved[fast] and tuple(best[fast]) == (20, -14) and mism[fast, 1] == 0
        assert not moved[still] and tuple(best[still]) == (0, 0)
    rng = np.random.default_rng(9)
    ref = (rng.random((80, 80)) < 0.05).astype(np.uint8)
    for _ in range(8):
        r, c = rng.integers(12, 60, 2)
        ref[r : r + rng.integers(2, 8), c : c + rng.integers(2, 8)] = 1
    cur = np.roll(ref, (7, -9), axis=(0, 1)) | (rng.random((80, 80)) < 0.02)
    ent = np.full((80, 80), 2, np.int32)
    for tol in (0, 1):
        _motion(cur, ref, entered=ent, args=(12, 2, 3, 400, 3, 0.6, 2, 2.0, tol, 0.2 * tol))


def test_a_long_face_moving_along_itself_has_an_ambiguous_shift():
    # a long face that moved 3 cells across itself: every shift of 3 across it and some
    # along it matches nearly as well (the aperture problem: the along-face speed is
    # unknown); a compact box's shift is unique
    ref = _rect((80, 80), 40, 41, 10, 70) | _rect((80, 80), 10, 14, 10, 14)
    cur = _rect((80, 80), 43, 44, 10, 70) | _rect((80, 80), 13, 17, 12, 16)
    labels, n = R.label_regions(cur.astype(np.uint8))
    ent = np.full(cur.shape, 4, np.int32)
    args = (6, 1, 3, 4000, 1, 1.0, 0, 0.0, 0, 0.0)
    out = R.region_motion_kernel(labels, n, ref.astype(np.uint8), ent, *args)
    want = RR.region_motion_reference(labels, n, ref.astype(np.uint8), ent, *args)
    for a, b in zip(out, want, strict=True):
        np.testing.assert_array_equal(a, b)
    moved, best, _, amb = out
    face, box = labels[43, 40], labels[15, 14]
    assert moved[box] and not amb[box] and tuple(best[box]) == (3, 2)
    assert moved[face] and amb[face] and best[face, 0] == 3


def _cells_with_particles(rng, ncells, per_cell):  # type: ignore[no-untyped-def]
    counts = rng.integers(0, per_cell, ncells)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    n = int(start[-1])
    slow = rng.random(n) < 0.4
    speed = np.where(slow, rng.random(n) * 0.4, 0.6 + rng.random(n) * 10)
    ang = rng.random(n) * 2 * np.pi
    vx = (speed * np.cos(ang)).astype(np.float32)
    vy = (speed * np.sin(ang)).astype(np.float32)
    w = rng.random(n).astype(np.float32)
    return start, vx, vy, w


def test_moved_cells_kernel_matches_twin():
    rng = np.random.default_rng(2)
    for size, factor in ((12, 2), (13, 2), (10, 3), (8, 1)):
        cs = -(-size // factor)
        labels = rng.integers(0, 5, (cs, cs)).astype(np.int32)
        moved = np.array([False, True, False, True, True])
        got = R.moved_cells_kernel(labels, moved, size, factor)
        want = RR.moved_cells_reference(labels, moved, size, factor)
        np.testing.assert_array_equal(np.sort(got), want)
        assert np.unique(got).size == got.size
        r, c = np.divmod(got, size)
        assert moved[labels[r // factor, c // factor]].all()


def test_refute_static_kernel_matches_twin_and_keeps_cell_masses():
    rng = np.random.default_rng(11)
    size, factor = 12, 2
    ncells = size * size
    labels = rng.integers(0, 4, (6, 6)).astype(np.int32)
    moved = np.array([False, True, False, True])
    cs, svx, svy, sw = _cells_with_particles(rng, ncells, 40)  # > 8: summation order
    bs, bvx, bvy, bw = _cells_with_particles(rng, ncells, 12)
    rho_p = rng.random(ncells).astype(np.float32)
    rho_p[::5] = 0.0
    rho_b = np.array([bw[bs[c] : bs[c + 1]].sum() for c in range(ncells)], np.float32)
    cells = R.moved_cells_kernel(labels, moved, size, factor)
    no_gate = (np.zeros(cells.size, np.float32), np.zeros(cells.size, np.float32), 0.0)
    want_sw, want_bw = RR.refute_static_reference(
        cells, cs, svx, svy, sw, rho_p, bs, bvx, bvy, bw, rho_b, 0.5, *no_gate
    )
    got_sw, got_bw = sw.copy(), bw.copy()
    R.refute_static_kernel(
        cells, cs, svx, svy, got_sw, rho_p, bs, bvx, bvy, got_bw, rho_b, 0.5, *no_gate
    )
    np.testing.assert_array_equal(got_sw, want_sw)
    np.testing.assert_array_equal(got_bw, want_bw)
    fine_lab = labels[np.arange(size)[:, None] // factor, np.arange(size)[None, :] // factor]
    refuted = moved[fine_lab].reshape(-1)
    changed = 0
    for c in range(ncells):
        p, b = slice(cs[c], cs[c + 1]), slice(bs[c], bs[c + 1])
        fast_p = np.hypot(svx[p], svy[p]) >= 0.5
        fast_b = np.hypot(bvx[b], bvy[b]) >= 0.5
        # every cell keeps its persistent weight sum and its new-born mass
        assert got_sw[p].sum() == pytest.approx(sw[p].sum(), rel=1e-5, abs=1e-7)
        assert got_bw[b].sum() == pytest.approx(bw[b].sum(), rel=1e-5, abs=1e-7)
        if not refuted[c]:
            np.testing.assert_array_equal(got_sw[p], sw[p])
            np.testing.assert_array_equal(got_bw[b], bw[b])
            continue
        if rho_p[c] > 0 and fast_p.any() and (~fast_p).any():
            assert (got_sw[p][~fast_p] == 0).all() and (got_sw[p][fast_p] > 0).all()
            changed += 1
        elif not fast_p.any():  # only slow particles: kept
            np.testing.assert_array_equal(got_sw[p], sw[p])
        if fast_b.any() and (~fast_b).any():
            assert (got_bw[b][~fast_b] == 0).all()
    assert changed > 5


def test_velocity_gate_keeps_the_particles_that_agree_with_the_region():
    rng = np.random.default_rng(12)
    size, factor = 12, 2
    ncells = size * size
    labels = rng.integers(0, 4, (6, 6)).astype(np.int32)
    moved = np.array([False, True, False, True])
    cs, svx, svy, sw = _cells_with_particles(rng, ncells, 40)
    bs, bvx, bvy, bw = _cells_with_particles(rng, ncells, 12)
    rho_p = rng.random(ncells).astype(np.float32)
    rho_b = np.array([bw[bs[c] : bs[c + 1]].sum() for c in range(ncells)], np.float32)
    cells = R.moved_cells_kernel(labels, moved, size, factor)
    gvx = rng.uniform(-6, 6, cells.size).astype(np.float32)
    gvy = rng.uniform(-6, 6, cells.size).astype(np.float32)
    gate = 3.0
    args = (cells, cs, svx, svy, sw, rho_p, bs, bvx, bvy, bw, rho_b, 0.5, gvx, gvy, gate)
    want_sw, want_bw = RR.refute_static_reference(*args)
    got_sw, got_bw = sw.copy(), bw.copy()
    R.refute_static_kernel(
        cells, cs, svx, svy, got_sw, rho_p, bs, bvx, bvy, got_bw, rho_b, 0.5, gvx, gvy, gate
    )
    np.testing.assert_array_equal(got_sw, want_sw)
    np.testing.assert_array_equal(got_bw, want_bw)
    gated = 0
    for i, c in enumerate(cells):
        p = slice(cs[c], cs[c + 1])
        assert got_sw[p].sum() == pytest.approx(sw[p].sum(), rel=1e-5, abs=1e-7)
        fast = np.hypot(svx[p], svy[p]) >= 0.5
        near = fast & (np.hypot(svx[p] - gvx[i], svy[p] - gvy[i]) <= gate)
        if rho_p[c] > 0 and near.any() and not near.all():
            # only the fast particles near the region's velocity keep weight
            assert (got_sw[p][~near] == 0).all() and (got_sw[p][near] > 0).all()
            gated += 1
    assert gated > 5


def test_manoeuvre_noise_kernel_matches_twin_and_spares_static_and_unmoved_cells():
    from dogm_pipeline.filter.kernels import make_normal_table, stream_key

    rng = np.random.default_rng(5)
    size, factor = 12, 2
    labels = rng.integers(0, 4, (6, 6)).astype(np.int32)
    moved = np.array([False, True, False, True])
    start, vx, vy, _ = _cells_with_particles(rng, size * size, 6)
    vx[::7] = 0.0
    vy[::7] = 0.0  # static hypotheses
    vx[3] = 24.9  # clamped at 25 m/s once the noise pushes it over
    normals = make_normal_table(0)
    key = stream_key(0, 3, 6)
    chosen = R.moved_cells_kernel(labels, moved, size, factor)
    want = RR.manoeuvre_noise_reference(chosen, start, vx, vy, normals, key, 0.7, 25.0)
    gx, gy = vx.copy(), vy.copy()
    R.manoeuvre_noise_kernel(chosen, start, gx, gy, normals, key, 0.7, 25.0)
    np.testing.assert_array_equal(gx, want[0])
    np.testing.assert_array_equal(gy, want[1])
    fine_lab = labels[np.arange(size)[:, None] // factor, np.arange(size)[None, :] // factor]
    cells = np.repeat(np.arange(size * size), np.diff(start))
    in_moved = moved[fine_lab.reshape(-1)[cells]]
    static = (vx == 0) & (vy == 0)
    changed = (gx != vx) | (gy != vy)
    assert not changed[~in_moved].any() and not changed[static].any()
    assert changed[in_moved & ~static].mean() > 0.99
    assert np.hypot(gx, gy).max() <= 25.0 + 1e-4


def test_manoeuvre_noise_only_above_the_process_noise():
    base, _ = _box_filter(True, manoeuvre_accel_noise_mps2=0.0)
    same, _ = _box_filter(True, manoeuvre_accel_noise_mps2=2.0)  # = accel_noise_mps2
    noisy, _ = _box_filter(True)
    np.testing.assert_array_equal(base.particles()[2], same.particles()[2])
    assert not np.array_equal(base.particles()[2], noisy.particles()[2])


def _label_at(pf: ParticleFilter, center: tuple[float, float], x: float, y: float) -> int:
    """The refuter's coarse label under the world point (x, y)."""
    ref = pf.refuter
    assert ref is not None
    half = 0.5 * pf.config.size_cells * pf.config.resolution_m
    r = int((half - (x - center[0])) / ref.coarse_m)
    c = int((half - (y - center[1])) / ref.coarse_m)
    return int(ref.labels[r, c])


def test_ego_moving_at_default_resolution_static_box_stays_and_mover_shift_is_right():
    # 0.1 m cells, 0.2 m coarse cells (factor 2), the grid shifting under a moving ego:
    # the static box is never found moving, the moving box is, with its displacement over
    # the cycle in coarse cells (rows grow along -x, columns along -y)
    cfg = FilterConfig(size_cells=300, num_persistent=300_000, num_birth=30_000, seed=0)
    pf = ParticleFilter(cfg)
    ref = pf.refuter
    assert ref is not None and ref.factor == 2
    heading, speed, found = 0.5, 10.0, 0
    for k in range(12):
        t = 0.05 * k
        ego = (8.0 * t, -3.0 * t)
        mover = [
            2 + speed * t * np.cos(heading),
            -6 + speed * t * np.sin(heading),
            heading,
            4.5,
            2.0,
        ]
        boxes = np.array([mover, [6.0, 7.0, 0.3, 4.5, 2.0]])
        pf.place_grid(*ego)
        pose = pf.grid_pose()
        zo, zf = perfect_measurement(cfg.grid, (pose.x_m, pose.y_m), boxes)
        pf.step(zo, zf, int(round(t * 1e6)))
        if k == 0:
            continue
        center = (pose.x_m, pose.y_m)
        s_lab, m_lab = _label_at(pf, center, 6.0, 7.0), _label_at(pf, center, *mover[:2])
        assert s_lab > 0 and m_lab > 0 and s_lab != m_lab
        assert not ref.moved_regions[s_lab], k
        assert tuple(ref.best_shift[s_lab]) == (0, 0), k
        if ref.moved_regions[m_lab]:
            found += 1
            step = speed * 0.05 / ref.coarse_m  # 2.5 coarse cells per cycle
            want = (-step * np.cos(heading), -step * np.sin(heading))
            assert abs(ref.best_shift[m_lab, 0] - want[0]) <= 1.0, (k, ref.best_shift[m_lab])
            assert abs(ref.best_shift[m_lab, 1] - want[1]) <= 1.0, (k, ref.best_shift[m_lab])
    assert found >= 9


def test_creeping_box_at_two_hertz_is_not_refuted():
    # 0.4 m/s at 2 Hz moves 0.2 m, one coarse cell, between keyframes: too slow to refute
    # the particles below 0.5 m/s (refutation_min_speed_mps)
    speeds = {}
    for refute in (False, True):
        cfg = FilterConfig.small(static_refutation=refute, seed=0)
        pf = ParticleFilter(cfg)
        for k in range(10):
            t = 0.5 * k
            pf.place_grid(0.0, 0.0)
            box = np.array([[5 + 0.4 * t, -8.0, 0.0, 4.5, 2.0]])
            zo, zf = perfect_measurement(cfg.grid, (0.0, 0.0), box)
            pf.step(zo, zf, int(round(t * 1e6)))
            if refute:
                assert pf.refuter is not None and pf.refuter.moved == 0, k
        x, y, vx, vy, w = pf.persistent()
        speeds[refute] = float(np.sum(w * np.hypot(vx, vy)) / np.sum(w))
    assert speeds[True] == speeds[False]


def test_a_reference_older_than_the_max_age_is_dropped():
    cfg = FilterConfig.small(refutation_max_age_s=0.5)
    ref = R.StaticRefuter(cfg)
    z = np.zeros(cfg.num_cells, np.float32)
    ref.find(z, z, 0, 0, 0)
    ref.find(z, z, 2_000_000, 0, 0)  # 2 s later: nothing to match against
    assert ref.regions == 0 and [t for t, *_ in ref.history] == [2_000_000]


def test_reference_is_newest_old_enough_else_oldest():
    ref = R.StaticRefuter(FilterConfig.small(refutation_baseline_s=0.1))
    assert ref.reference(0) is None
    mask = np.zeros((400, 400), np.uint8)
    ref.history = [(t, 0, 0, mask) for t in (0, 50_000, 100_000, 150_000)]
    assert ref.reference(160_000) == 1  # the newest >= 0.1 s old: t = 0.05 s
    assert ref.reference(200_000) == 2
    assert ref.reference(250_000) == 3
    assert ref.reference(90_000) == 0  # none old enough: the oldest


def test_history_drops_entries_older_than_the_reference():
    cfg = FilterConfig.small(refutation_baseline_s=0.1)
    ref = R.StaticRefuter(cfg)
    z = np.zeros(cfg.num_cells, np.float32)
    for k in range(8):
        ref.find(z, z, k * 50_000, 0, 0)
    assert [t for t, *_ in ref.history] == [250_000, 300_000, 350_000]


def _box_filter(refute: bool, **overrides: float) -> tuple[ParticleFilter, float]:
    """A 10 m/s box seen by the perfect sensor for 0.25 s (it still covers the rear of
    where it appeared); returns the filter and the static (slower than 0.5 m/s) share of
    the persistent weight inside the box (0.24 without the refutation, 0 with it)."""
    cfg = FilterConfig.small(static_refutation=refute, seed=0, **overrides)
    pf = ParticleFilter(cfg)
    for k in range(6):
        t = 0.05 * k
        pf.place_grid(0.0, 0.0)
        box = np.array([[5 + 10 * t, -8.0, 0.0, 4.5, 2.0]])
        zo, zf = perfect_measurement(cfg.grid, (0.0, 0.0), box)
        pf.step(zo, zf, int(round(t * 1e6)))
    x, y, vx, vy, w = pf.persistent()
    inside = (np.abs(x - (5 + 10 * 0.25)) < 2.0) & (np.abs(y + 8.0) < 0.8)
    slow = np.hypot(vx, vy) < 0.5
    return pf, float(w[inside & slow].sum() / w[inside].sum())


def test_refutation_removes_static_weight_from_a_moving_box_and_keeps_cell_masses():
    pf_on, slow_on = _box_filter(True)
    pf_off, slow_off = _box_filter(False)
    assert pf_on.refuter is not None and pf_on.refuter.moved >= 1
    assert pf_off.refuter is None
    assert slow_off > 0.15 and slow_on < 0.1 * slow_off
    # within the cycle the refutation only moves weight inside cells: each cell's
    # persistent weights still sum to its rho_p
    x, y, _, _, w = pf_on.persistent()
    cells = np.repeat(np.arange(pf_on.ncells), np.diff(pf_on.cell_start))
    sums = np.bincount(cells, weights=w.astype(np.float64), minlength=pf_on.ncells)
    has = np.diff(pf_on.cell_start) > 0
    np.testing.assert_allclose(sums[has], pf_on.rho_p[has], atol=1e-6)


@pytest.mark.parametrize(
    "field, value",
    [
        ("refutation_cell_m", 0.0),
        ("refutation_occupied_mass", 0.0),
        ("refutation_baseline_s", -1.0),
        ("refutation_max_age_s", 0.0),
        ("refutation_min_speed_mps", -1.0),
        ("refutation_max_speed_mps", 0.0),
        ("refutation_max_ratio", 1.5),
        ("refutation_free_mass", 2.0),
        ("refutation_max_shift_cells", 0),
        ("refutation_min_cells", 0),
        ("refutation_min_gain_cells", 1.5),
        ("refutation_min_entered_cells", -1),
        ("refutation_max_cells", True),
        ("manoeuvre_accel_noise_mps2", -1.0),
        ("refutation_source_weight", -0.5),
        ("refutation_bridge_cells", 5),
        ("refutation_bridge_cells", -1),
        ("refutation_bridge_cells", 1.5),
    ],
)
def test_config_rejects_bad_refutation_parameters(field, value):
    with pytest.raises(ConfigError, match=field):
        FilterConfig(**{field: value})


def test_config_rejects_a_max_age_below_the_baseline():
    with pytest.raises(ConfigError, match="refutation_baseline_s <= refutation_max_age_s"):
        FilterConfig(refutation_baseline_s=0.5, refutation_max_age_s=0.2)


def test_only_references_past_the_max_age_are_dropped():
    cfg = FilterConfig.small(refutation_baseline_s=0.1, refutation_max_age_s=1.0)
    ref = R.StaticRefuter(cfg)
    z = np.zeros(cfg.num_cells, np.float32)
    for t in (0, 980_000, 1_020_000):
        ref.find(z, z, t, 0, 0)
    # at 1.02 s the entry of 0 s is too old, the one of 0.98 s is kept (and used)
    assert [t for t, *_ in ref.history] == [980_000, 1_020_000]


def test_config_rejects_min_cells_above_max_cells():
    with pytest.raises(ConfigError, match="refutation_min_cells <= refutation_max_cells"):
        FilterConfig(refutation_min_cells=10, refutation_max_cells=5)


@pytest.mark.parametrize(("dt_s", "gated"), [(0.05, False), (0.5, True)])
def test_velocity_gate_only_where_the_shift_resolves_the_slowest_speed(dt_s, gated):
    # a box at 10 m/s is found moving between 20 Hz sweeps and between 2 Hz keyframes; only
    # at 2 Hz is one coarse cell / age (0.4 m/s, 0.8 m/s with the tolerance) finer than
    # refutation_min_speed_mps, so only there do the moved cells get a velocity gate
    cfg = FilterConfig.small()
    ref = R.StaticRefuter(cfg)
    free = np.full(cfg.num_cells, 0.8, np.float32)  # every occupied cell enters free space
    moved = []
    for k in range(3):
        t = dt_s * k
        box = np.array([[-10.0 + 10.0 * t, 3.0, 0.0, 4.5, 2.0]])
        zo, _ = perfect_measurement(cfg.grid, (0.0, 0.0), box)
        ref.find(zo.reshape(-1), free, int(round(t * 1e6)), 0, 0)
        if k:
            moved.append(ref.moved)
            assert ref.cells.size > 0
            assert (ref.gate_mps > 0.0) == gated, (k, ref.gate_mps)
    assert all(moved)
    off = R.StaticRefuter(FilterConfig.small(refutation_velocity_gate=False))
    for k in range(2):
        t = dt_s * k
        box = np.array([[-10.0 + 10.0 * t, 3.0, 0.0, 4.5, 2.0]])
        zo, _ = perfect_measurement(cfg.grid, (0.0, 0.0), box)
        off.find(zo.reshape(-1), free, int(round(t * 1e6)), 0, 0)
    assert off.moved and off.gate_mps == 0.0


def _outline(shift: int, parked: bool) -> np.ndarray:
    """(400 x 400 flat) occupied mass of FilterConfig.small(): a vehicle's rear face across
    its motion and its side along it, one cell apart, moved ``shift`` columns; with
    ``parked`` a parked car one cell beside the side."""
    g = np.zeros((400, 400), np.float32)
    g[200:214, 100 + shift : 102 + shift] = 1.0
    g[200:202, 103 + shift : 143 + shift] = 1.0
    if parked:
        g[203:207, 120:141] = 1.0
    return g.reshape(-1)


@pytest.mark.parametrize("parked", [False, True])
def test_a_side_moves_with_the_face_it_is_bridged_to_and_a_parked_car_stays(parked):
    # at 2 Hz (tolerance 1, gain fraction 0.4) the side, sliding along itself by 12 cells,
    # lowers its mismatch by 22 of its 80 cells (< 0.4): alone it does not move. Bridged
    # to the rear face (which moves alone), the group moves, and the side with it. A parked
    # car bridged into the group keeps its own best shift (zero) and never moves
    found = {}
    for bridge in (0, 1):
        cfg = FilterConfig.small(refutation_bridge_cells=bridge)
        ref = R.StaticRefuter(cfg)
        free = np.full(cfg.num_cells, 0.8, np.float32)  # every occupied cell entered
        ref.find(_outline(0, parked), free, 0, 0, 0)
        ref.find(_outline(12, parked), free, 500_000, 0, 0)
        assert ref.tolerance == 1
        face, side = ref.labels[205, 112], ref.labels[200, 130]
        assert face != side and ref.moved_regions[face]
        assert tuple(ref.best_shift[side]) == (0, 12) and tuple(ref.mismatch[side]) == (22, 0)
        found[bridge] = bool(ref.moved_regions[side])
        if parked:
            car = ref.labels[204, 121]
            assert car not in (0, face, side) and not ref.moved_regions[car]
            assert not np.isin(
                ref.cells, np.flatnonzero(_outline(0, True) > _outline(0, False))
            ).any()
    assert not found[0]
    # with the parked car in the group the group does not move, and the side stays as alone
    assert found[1] == (not parked)
