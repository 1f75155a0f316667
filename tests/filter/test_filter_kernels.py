"""Every filter kernel against its numpy twin, and the per-step identities of the filter."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dogm_pipeline.filter import kernels as K
from dogm_pipeline.filter import kernels_reference as R
from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.particle_filter import ParticleFilter

SIZE = 64
RES = 0.2
HALF = 0.5 * SIZE * RES
NCELLS = SIZE * SIZE


#: the kernels' acceleration arguments for constant velocity: empty packed arrays
EMPTY2 = tuple(np.zeros(0, np.uint32) for _ in range(2))

NO_ACCEL = (EMPTY2[0], 1.0, 0.0, 1.0)


def _particles(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-HALF - 1, HALF + 1, n).astype(np.float32)
    y = rng.uniform(-HALF - 1, HALF + 1, n).astype(np.float32)
    vx = rng.normal(0, 5, n).astype(np.float32)
    vy = rng.normal(0, 5, n).astype(np.float32)
    w = rng.uniform(0, 0.01, n).astype(np.float32)
    return [x, y, vx, vy, w]


@pytest.fixture(scope="module")
def normals() -> np.ndarray:
    return K.make_normal_table(3)


@pytest.fixture(scope="module")
def disk() -> np.ndarray:
    return K.make_disk_table(3)


def _sorted_state(n: int = 20000, seed: int = 1):
    x, y, vx, vy, w = _particles(n, seed)
    cell = R.cell_of(x, y, HALF, 1 / RES, SIZE)
    order, cell_start = R.sort_reference(cell, NCELLS)
    return [a[order].copy() for a in (x, y, vx, vy, w)], cell_start


@pytest.mark.parametrize("keep_static", [False, True])
def test_predict_kernel_matches_twin(normals, keep_static):
    p = _particles(5000)
    p[2][::3] = 0.0  # every third particle exactly static
    p[3][::3] = 0.0
    args = dict(shift_x_m=0.4, shift_y_m=-0.2, dt_s=0.05, vel_std=0.3,
                pos_corr=0.01, pos_std=0.002, max_speed=12.0, keep_static=keep_static)  # fmt: skip
    key = K.stream_key(5, 7, 1)
    ref = R.predict_reference(
        *[a.copy() for a in p[:4]], *args.values(), normals, key, HALF, 1 / RES, SIZE
    )
    cell = np.zeros(5000, np.int32)
    hist = np.zeros((3, NCELLS), np.int32)
    work = [a.copy() for a in p[:4]]
    K.predict_kernel(
        *work, 5000, *args.values(), normals, key, HALF, 1 / RES, SIZE, cell, hist, *NO_ACCEL,
    )  # fmt: skip
    # float32 arithmetic in the same order (the speed clamp in float64): bit-identical
    for got, want in zip(work, ref[:4], strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(cell, ref[4])
    np.testing.assert_array_equal(hist.sum(0), np.bincount(ref[4][ref[4] >= 0], minlength=NCELLS))
    assert np.hypot(work[2], work[3]).max() <= 12.0 + 1e-4
    static = (p[2] == 0) & (p[3] == 0)
    if keep_static:
        # a static particle keeps v = 0 exactly and only follows the grid shift
        assert not work[2][static].any() and not work[3][static].any()
        want_x = p[0][static] - np.float32(0.4)
        np.testing.assert_array_equal(work[0][static], want_x)
    else:
        assert np.hypot(work[2][static], work[3][static]).min() > 0.0  # they diffuse


def test_zero_noise_prediction_is_exact_constant_velocity(normals):
    x, y, vx, vy, _ = _particles(1000)
    work = [a.copy() for a in (x, y, vx, vy)]
    cell = np.zeros(1000, np.int32)
    hist = np.zeros((1, NCELLS), np.int32)
    K.predict_kernel(*work, 1000, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1e9, True, normals,
                     K.stream_key(0, 0, 1), HALF, 1 / RES, SIZE, cell, hist, *NO_ACCEL)  # fmt: skip
    # float32 arithmetic, like the state
    np.testing.assert_array_equal(work[0], x + vx * np.float32(0.1))
    np.testing.assert_array_equal(work[1], y + vy * np.float32(0.1))
    np.testing.assert_array_equal(work[2], vx)
    np.testing.assert_array_equal(work[3], vy)


@pytest.mark.parametrize("keep_static", [False, True])
def test_predict_kernel_constant_acceleration_matches_twin(normals, keep_static):
    p = _particles(5000, seed=11)
    p[2][::3] = 0.0  # every third particle exactly static, with zero acceleration
    p[3][::3] = 0.0
    rng = np.random.default_rng(12)
    a = [rng.normal(0, 2, 5000).astype(np.float32) for _ in range(2)]
    a[0][1::7] = 30.0  # beyond max_accel: clamped
    for k in range(2):
        a[k][::3] = 0.0
    # zero velocity but an acceleration: not a static hypothesis (predict's fast path for
    # static particles must leave these to the general case)
    p[2][1::9] = 0.0
    p[3][1::9] = 0.0
    args = dict(shift_x_m=0.4, shift_y_m=-0.2, dt_s=0.05, vel_std=0.3,
                pos_corr=0.01, pos_std=0.002, max_speed=12.0, keep_static=keep_static)  # fmt: skip
    acc = dict(accel_decay=0.97, accel_std=0.25, max_accel=4.0)
    packed = K.pack_accel(*a, 4.0)  # the component beyond 4 is stored as 4
    key = K.stream_key(5, 7, 1)
    ref = R.predict_reference(
        *[v.copy() for v in p[:4]], *args.values(), normals, key, HALF, 1 / RES, SIZE,
        packed.copy(), *acc.values(),
    )  # fmt: skip
    cell = np.zeros(5000, np.int32)
    hist = np.zeros((3, NCELLS), np.int32)
    work = [v.copy() for v in p[:4]]
    wacc = packed.copy()
    K.predict_kernel(
        *work, 5000, *args.values(), normals, key, HALF, 1 / RES, SIZE, cell, hist, wacc,
        *acc.values(),
    )  # fmt: skip
    for got, want in zip([*work, cell, wacc], ref, strict=True):
        np.testing.assert_array_equal(got, want)
    wa = K.unpack_accel(wacc, 4.0)
    assert np.hypot(wa[0], wa[1]).max() <= 4.0 + 1e-3  # clamped (plus half a quantum)
    static = (p[2] == 0) & (p[3] == 0) & (a[0] == 0) & (a[1] == 0)
    assert np.hypot(work[2][1::9], work[3][1::9]).min() > 0.0  # accelerated out of v = 0
    if keep_static:  # a static hypothesis (v = 0, a = 0) stays exactly static
        for arr in (wa[0], wa[1], work[2], work[3]):
            assert not arr[static].any()
        np.testing.assert_array_equal(work[0][static], p[0][static] - np.float32(0.4))
        np.testing.assert_array_equal(work[1][static], p[1][static] + np.float32(0.2))


def test_zero_noise_prediction_is_exact_constant_acceleration(normals):
    x, y, vx, vy, _ = _particles(1000)
    rng = np.random.default_rng(2)
    packed = K.pack_accel(rng.uniform(-2, 2, 1000), rng.uniform(-2, 2, 1000), 4.0)
    ax, ay = K.unpack_accel(packed, 4.0)  # the stored (quantized) accelerations
    work = [a.copy() for a in (x, y, vx, vy)]
    wacc = packed.copy()
    cell = np.zeros(1000, np.int32)
    hist = np.zeros((1, NCELLS), np.int32)
    K.predict_kernel(*work, 1000, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1e9, False, normals,
                     K.stream_key(0, 0, 1), HALF, 1 / RES, SIZE, cell, hist, wacc, 1.0, 0.0,
                     4.0)  # fmt: skip
    f32 = np.float32
    dt, h = f32(0.1), f32(0.5 * 0.1 * 0.1)
    np.testing.assert_array_equal(work[0], x + vx * dt + h * ax)
    np.testing.assert_array_equal(work[1], y + vy * dt + h * ay)
    np.testing.assert_array_equal(work[2], vx + dt * ax)
    np.testing.assert_array_equal(work[3], vy + dt * ay)
    np.testing.assert_array_equal(wacc, packed)  # no decay, no noise: a is kept exactly


def _chunk_histograms(cell: np.ndarray, nchunks: int) -> np.ndarray:
    """(nchunks, NCELLS) int32 cell histograms of the particle chunks, as predict_kernel
    writes them (chunks are whole PARTICLE_BLOCKs)."""
    n = cell.size
    nblocks = -(-n // K.PARTICLE_BLOCK)
    hist = np.zeros((nchunks, NCELLS), np.int32)
    for ch in range(nchunks):
        lo = nblocks * ch // nchunks * K.PARTICLE_BLOCK
        hi = min(nblocks * (ch + 1) // nchunks * K.PARTICLE_BLOCK, n)
        c = cell[lo:hi]
        hist[ch] = np.bincount(c[c >= 0], minlength=NCELLS)
    return hist


@pytest.mark.parametrize("nchunks", [1, 2, 5])
def test_counting_sort_matches_stable_argsort(nchunks, normals):
    x, y, vx, vy, w = _particles(30000, seed=4)
    cell = R.cell_of(x, y, HALF, 1 / RES, SIZE).astype(np.int32)
    n = cell.size
    hist = _chunk_histograms(cell, nchunks)
    cell_start = np.zeros(NCELLS + 1, np.int64)
    blocks = np.zeros((NCELLS + K.SCAN_BLOCK - 1) // K.SCAN_BLOCK, np.int64)
    K.sort_offsets_kernel(hist, cell_start, blocks)
    out = [np.zeros(n, np.float32) for _ in range(5)]
    K.scatter_kernel(x, y, vx, vy, w, cell, n, 0.995, hist, *out, *EMPTY2)
    order, ref_start = R.sort_reference(cell.astype(np.int64), NCELLS)
    np.testing.assert_array_equal(cell_start, ref_start)
    m = order.size
    # the weights get the survival factor on the way (float32, as predicted weights)
    for got, src in zip(out, (x, y, vx, vy, w * np.float32(0.995)), strict=True):
        np.testing.assert_array_equal(got[:m], src[order])
    # accelerations go along when given
    acc = K.pack_accel(vx * np.float32(0.1), vy * np.float32(-0.05), 4.0)
    oacc = np.zeros(n, np.uint32)
    hist2 = _chunk_histograms(cell, nchunks)
    K.sort_offsets_kernel(hist2, cell_start, blocks)
    out2 = [np.zeros(n, np.float32) for _ in range(5)]
    K.scatter_kernel(x, y, vx, vy, w, cell, n, 1.0, hist2, *out2, acc, oacc)
    np.testing.assert_array_equal(oacc[:m], acc[order])


def _update_inputs(seed: int = 2):
    rng = np.random.default_rng(seed)
    (x, y, vx, vy, w), cell_start = _sorted_state(seed=seed)
    m_free_prev = rng.uniform(0, 1, NCELLS).astype(np.float32)
    z_occ = rng.uniform(1e-4, 0.95, NCELLS).astype(np.float32)
    z_free = (rng.uniform(0, 1, NCELLS) * (1 - z_occ)).astype(np.float32)
    empty = rng.random(NCELLS) < 0.3
    z_occ[empty] = 0.0
    z_free[empty] = 0.0
    return (x, y, vx, vy, w), cell_start, m_free_prev, z_occ, z_free


def _no_moments(ncells=NCELLS):
    """update_kernel's trailing arguments without the fused moments."""
    e = np.zeros(0, np.float32)
    return (False, e, e, 0.5, 4.0, 0.01, np.zeros((2, ncells), np.float32),
            np.zeros((3, ncells), np.float32), np.zeros(ncells, np.int32),
            np.zeros(ncells, np.float32))  # fmt: skip


def _run_update(
    w, cell_start, m_free_prev, z_occ, z_free, alpha=0.9, ps=0.99, pb=0.02, min_occ=0.0,
    m_occ_prev=None,
):  # fmt: skip
    """Runs the update; returns the persistent weights with the per-cell factor applied."""
    outs = [np.zeros(NCELLS, np.float32) for _ in range(5)]
    ratio = np.zeros(NCELLS, np.float64)
    wk = w.copy()
    prev = np.zeros(0, np.float32) if m_occ_prev is None else m_occ_prev
    K.update_kernel(
        cell_start, wk, m_free_prev, z_occ, z_free, alpha, ps, pb, min_occ, prev, 0.2, *outs,
        ratio, *_no_moments(),
    )  # fmt: skip
    np.testing.assert_array_equal(wk, w)  # the weights themselves are not rewritten
    cid = np.repeat(np.arange(NCELLS), np.diff(cell_start))
    return w.astype(np.float64) * ratio[cid], outs, ratio


@pytest.mark.parametrize(("min_occ", "first_sight"), [(0.0, False), (0.3, False), (0.3, True)])
def test_update_kernel_matches_twin(min_occ, first_sight):
    (_, _, _, _, w), cs, mfp, zo, zf = _update_inputs()
    rng = np.random.default_rng(8)
    mop = (rng.uniform(0, 0.3, NCELLS) * (1 - mfp)).astype(np.float32) if first_sight else None
    mfp_fs = (mfp * (rng.random(NCELLS) < 0.2)).astype(np.float32) if first_sight else mfp
    _, outs, ratio = _run_update(w, cs, mfp_fs, zo, zf, min_occ=min_occ, m_occ_prev=mop)
    ref = R.update_reference(cs, w, mfp_fs, zo, zf, 0.9, 0.99, 0.02, min_occ, mop, 0.2)
    np.testing.assert_allclose(ratio, ref[0], rtol=1e-6, atol=1e-9)
    for got, want in zip(outs, ref[1:], strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("min_occ", [0.0, 0.3])
def test_update_bookkeeping_and_split_identities(min_occ):
    (_, _, _, _, w), cs, mfp, zo, zf = _update_inputs(seed=5)
    wk, (mo, mf, mo_pred, rho_b, rho_p), _ = _run_update(w, cs, mfp, zo, zf, min_occ=min_occ)
    counts = np.diff(cs)
    cid = np.repeat(np.arange(NCELLS), counts)
    sums = np.bincount(cid, weights=wk.astype(np.float64), minlength=NCELLS)
    has = counts > 0
    # persistent weights of each cell sum to rho_p (1e-6)
    np.testing.assert_allclose(sums[has], rho_p[has], atol=1e-6)
    # rho_b + rho_p = m_O where particles or new-born ones carry the mass; both >= 0
    gated = mo < min_occ
    carried = has | ~gated
    np.testing.assert_allclose((rho_b + rho_p)[carried], mo[carried], atol=1e-6)
    assert (rho_b >= 0).all() and (rho_p >= 0).all()
    assert (rho_b[gated] == 0).all()  # no births below birth_min_occ
    # no prediction: everything is new-born, or nothing where the gate holds
    np.testing.assert_allclose(rho_b[~has & ~gated], mo[~has & ~gated], atol=1e-7)
    assert (rho_p[~has] == 0).all()
    if min_occ > 0:
        assert (~has & gated & (mo > 0)).any()  # the gated, empty case is exercised
    # m_O,pred limited to p_S; masses valid
    assert mo_pred.max() <= 0.99 + 1e-7
    assert (mo >= 0).all() and (mf >= 0).all() and (mo + mf <= 1 + 1e-6).all()
    # the update ran in cells without predicted particles too (measurement alone)
    obs = ~has & (zo > 0.5)
    want, _ = R.ds_combine_reference(
        0.0,
        np.minimum(0.9 * mfp[obs].astype(np.float64), 1.0),
        zo[obs].astype(np.float64),
        zf[obs].astype(np.float64),
    )
    assert obs.any() and (mo[obs] > 0.1).all()
    np.testing.assert_allclose(mo[obs], want, rtol=1e-6)


prob = st.floats(0.0, 1.0, allow_nan=False)


@st.composite
def masses(draw):
    a = draw(prob)
    b = draw(prob) * (1.0 - a)
    return a, b


@given(masses(), masses())
@settings(max_examples=300, deadline=None)
def test_dempster_combination_properties(pred, meas):
    mo, mf = K.ds_combine(pred[0], pred[1], meas[0], meas[1])
    mo2, mf2 = K.ds_combine(meas[0], meas[1], pred[0], pred[1])
    if 1.0 - (pred[0] * meas[1] + pred[1] * meas[0]) > 1e-6:
        assert math.isclose(mo, mo2, abs_tol=1e-9) and math.isclose(mf, mf2, abs_tol=1e-9)
    # near total conflict the rounding of 1 - m_O - m_F (~1e-16) is divided by the small
    # normaliser: pred (1.19e-7, 1 - 1.19e-7) with meas (1, 0) gives m_O = 1 + 4e-10
    norm = 1.0 - (pred[0] * meas[1] + pred[1] * meas[0])
    tol = 1e-12 + (1e-15 / norm if norm > 1e-12 else 0.0)
    assert -tol <= mo <= 1 + tol and -tol <= mf <= 1 + tol and mo + mf <= 1 + max(tol, 1e-9)
    vo, vf = K.ds_combine(pred[0], pred[1], 0.0, 0.0)
    assert vo == pred[0] and vf == pred[1]
    r = R.ds_combine_reference(
        np.array([pred[0]]), np.array([pred[1]]), np.array([meas[0]]), np.array([meas[1]])
    )
    if 1.0 - (pred[0] * meas[1] + pred[1] * meas[0]) > 1e-12:
        assert math.isclose(r[0][0], mo, abs_tol=1e-12) and math.isclose(r[1][0], mf, abs_tol=1e-12)


@given(st.floats(0, 1), st.floats(0, 0.99), st.floats(1e-3, 1))
@settings(max_examples=200, deadline=None)
def test_birth_persistent_split_identities(m_o, m_pred, p_b):
    w = np.array([m_pred], np.float32) if m_pred > 0 else np.zeros(0, np.float32)
    cs = np.array([0, w.size], np.int64)
    outs = [np.zeros(1, np.float32) for _ in range(5)]
    # a measurement that gives m_O exactly m_o when nothing else is known
    K.update_kernel(cs, w, np.zeros(1, np.float32), np.array([m_o], np.float32),
                    np.zeros(1, np.float32), 1.0, 0.99, p_b, 0.0, np.zeros(0, np.float32),
                    0.2, *outs, np.zeros(1), *_no_moments(1))  # fmt: skip
    mo, _, mo_pred, rho_b, rho_p = (float(o[0]) for o in outs)
    assert math.isclose(rho_b + rho_p, mo, abs_tol=1e-6)
    want_b = mo * p_b * (1 - mo_pred) / (mo_pred + p_b * (1 - mo_pred))
    assert math.isclose(rho_b, want_b, rel_tol=1e-5, abs_tol=1e-7)
    if m_pred == 0:
        assert math.isclose(rho_b, mo, abs_tol=1e-7)


@given(st.floats(0.01, 1), st.floats(0, 0.99), st.floats(1e-3, 0.5), st.floats(0, 1))
@settings(max_examples=200, deadline=None)
def test_first_sight_birth_keeps_the_persistent_mass_to_what_it_predicted(m_o, m_pred, p_b, known):
    # a cell the grid knew and predicted nothing of: the persistent particles keep about
    # m_O * m_pred; one it knew or predicted (previous m_occ + m_free + m_pred >= known_mass,
    # 0.2 here): the plain split; in between, in between
    w = np.array([m_pred], np.float32) if m_pred > 0 else np.zeros(0, np.float32)
    cs = np.array([0, w.size], np.int64)
    outs = [np.zeros(1, np.float32) for _ in range(5)]
    prev = np.array([known], np.float32)  # previous m_occ, no free mass
    K.update_kernel(cs, w, np.zeros(1, np.float32), np.array([m_o], np.float32),
                    np.zeros(1, np.float32), 1.0, 0.99, p_b, 0.0, prev, 0.2, *outs,
                    np.zeros(1), *_no_moments(1))  # fmt: skip
    mo, _, mo_pred, rho_b, rho_p = (float(o[0]) for o in outs)
    pb = p_b + (1 - p_b) * min(max(1 - (float(prev[0]) + mo_pred) / 0.2, 0.0), 1.0)
    want_p = mo * mo_pred / (mo_pred + pb * (1 - mo_pred)) if m_pred > 0 else 0.0
    assert math.isclose(rho_p, want_p, rel_tol=1e-5, abs_tol=1e-6)
    if known == 0.0 and mo_pred < 0.002:  # (nearly) nothing known or predicted
        assert rho_p <= 1.02 * mo * mo_pred + 1e-6
    if (known >= 0.2 or mo_pred >= 0.2) and m_pred > 0:
        plain = mo * mo_pred / (mo_pred + p_b * (1 - mo_pred))
        assert math.isclose(rho_p, plain, rel_tol=1e-5, abs_tol=1e-6)


def test_allocate_kernel_exact_totals_and_twin():
    rng = np.random.default_rng(0)
    mass = rng.uniform(0, 1, NCELLS).astype(np.float32)
    mass[rng.random(NCELLS) < 0.5] = 0
    starts = np.zeros(NCELLS + 1, np.int64)
    blocks = np.zeros((NCELLS + K.SCAN_BLOCK - 1) // K.SCAN_BLOCK, np.float64)
    K.allocate_kernel(mass, 12345, 0.37, starts, blocks)
    ref = R.allocate_reference(mass, 12345, 0.37)
    assert np.abs(starts - ref).max() <= 1  # float64 scans in different block order
    assert starts[-1] == 12345 and (np.diff(starts) >= 0).all()
    assert (np.diff(starts)[mass == 0] == 0).all()
    expect = mass / mass.sum() * 12345
    assert np.abs(np.diff(starts) - expect).max() < 1.0 + 1e-9


def test_birth_kernel_matches_twin_and_bookkeeping(normals, disk):
    rng = np.random.default_rng(1)
    rho_b = np.where(rng.random(NCELLS) < 0.2, rng.uniform(0, 1, NCELLS), 0).astype(np.float32)
    free_prev = rng.uniform(0, 1, NCELLS).astype(np.float32)
    starts = R.allocate_reference(rho_b, 5000, 0.5)
    out = [np.zeros(5000, np.float32) for _ in range(5)]
    key = K.stream_key(1, 2, 3)
    common = (HALF, RES, SIZE, 0.3, 0.3, 8.0)
    K.birth_kernel(
        rho_b, starts, normals, disk, key, *common, True, 20.0, free_prev, 0.9, False, *out
    )
    for uniform, gate in ((True, False), (False, False), (True, True)):
        got = [np.zeros(5000, np.float32) for _ in range(5)]
        K.birth_kernel(
            rho_b, starts, normals, disk, key, *common, uniform, 20.0, free_prev, 0.9, gate, *got
        )
        ref = R.birth_reference(
            rho_b, starts, normals, disk, key, *common, uniform, 20.0, free_prev, 0.9, gate
        )
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_allclose(g, r, rtol=1e-5, atol=1e-5)
    bx, by, bvx, bvy, bw = out
    cell = R.cell_of(bx, by, HALF, 1 / RES, SIZE)
    counts = np.diff(starts)
    np.testing.assert_array_equal(
        cell, np.repeat(np.arange(NCELLS), counts)
    )  # jitter stays in cell
    sums = np.bincount(cell, weights=bw.astype(np.float64), minlength=NCELLS)
    has = counts > 0
    np.testing.assert_allclose(sums[has], rho_b[has], atol=1e-6)
    assert np.hypot(bvx, bvy).max() <= 20.0 + 1e-4


def test_birth_free_gate_scales_the_static_share(normals, disk):
    # two halves of the grid: believed free (predicted free mass 1) and unknown (0); with the
    # gate, exactly static new-borns (narrow std 0) appear only in the unknown half
    rho_b = np.full(NCELLS, 0.5, np.float32)
    free_prev = np.zeros(NCELLS, np.float32)
    free_prev[: NCELLS // 2] = 1.0 / 0.9  # alpha * m_free_prev = 1
    n = 40 * NCELLS
    starts = R.allocate_reference(rho_b, n, 0.5)
    cell = np.repeat(np.arange(NCELLS), np.diff(starts))
    freed = cell < NCELLS // 2
    for gate in (False, True):
        out = [np.zeros(n, np.float32) for _ in range(5)]
        key = K.stream_key(4, 0, 3)
        K.birth_kernel(
            rho_b, starts, normals, disk, key, HALF, RES, SIZE, 0.2, 0.0, 8.0, True, 20.0,
            free_prev, 0.9, gate, *out,
        )  # fmt: skip
        static = (out[2] == 0) & (out[3] == 0)
        assert abs(static[~freed].mean() - 0.2) < 0.02, gate
        if gate:
            assert not static[freed].any()
        else:
            assert abs(static[freed].mean() - 0.2) < 0.02


def test_moments_kernel_matches_numpy():
    (x, y, vx, vy, w), cs = _sorted_state(seed=7)
    mean = np.zeros((2, NCELLS), np.float32)
    cov = np.zeros((3, NCELLS), np.float32)
    cnt = np.zeros(NCELLS, np.int32)
    pi = np.zeros(NCELLS, np.float32)
    # the update's per-cell factor cancels in the moments; 0 marks cells without weight
    ratio = np.random.default_rng(8).uniform(0.2, 3.0, NCELLS)
    ratio[::7] = 0.0
    K.moments_kernel(cs, vx, vy, w, ratio, 0.5, 4.0, 0.01, mean, cov, cnt, pi)
    rm, rc, rn, rp = R.moments_reference(cs, vx, vy, w, ratio, 0.5, 4.0, 0.01)
    np.testing.assert_allclose(mean, rm, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(cov, rc, rtol=1e-4, atol=1e-4)
    np.testing.assert_array_equal(cnt, rn)
    np.testing.assert_allclose(pi, rp, atol=1e-5)
    # against np.average / np.cov on one well-filled cell
    assert not mean[:, ::7].any() and not pi[::7].any()
    c = int(np.argmax(np.diff(cs) * (ratio > 0)))
    sl = slice(cs[c], cs[c + 1])
    v = np.stack([vx[sl], vy[sl]]).astype(np.float64)
    ww = w[sl].astype(np.float64)
    np.testing.assert_allclose(mean[:, c], np.average(v, axis=1, weights=ww), rtol=1e-5)
    full = np.cov(v, aweights=ww, bias=True)
    np.testing.assert_allclose(cov[:, c], [full[0, 0], full[1, 1], full[0, 1]], rtol=1e-4)


def test_update_with_moments_gives_the_moments_kernels_bits():
    # the moments taken in the update's pass are those of the moments kernel run after it,
    # bit for bit, and the update's own outputs do not change; after the weights of a few
    # cells change, moments_cells_kernel brings those cells to the moments kernel's bits
    (x, y, vx, vy, w), cs = _sorted_state(seed=7)
    _, _, mfp, zo, zf = _update_inputs(seed=7)
    plain = [np.zeros(NCELLS, np.float32) for _ in range(5)]
    plain_ratio = np.zeros(NCELLS, np.float64)
    args = (cs, w, mfp, zo, zf, 0.9, 0.99, 0.02, 0.1, np.zeros(0, np.float32), 0.2)
    K.update_kernel(*args, *plain, plain_ratio, *_no_moments())
    outs = [np.zeros(NCELLS, np.float32) for _ in range(5)]
    ratio = np.zeros(NCELLS, np.float64)
    fused = _no_moments()[6:]
    K.update_kernel(*args, *outs, ratio, True, vx, vy, 0.5, 4.0, 0.01, *fused)
    np.testing.assert_array_equal(ratio, plain_ratio)
    for got, want in zip(outs, plain, strict=True):
        np.testing.assert_array_equal(got, want)
    assert (ratio > 0).sum() > NCELLS // 4 and (ratio == 0).any()  # both kinds of cell
    alone = _no_moments()[6:]
    K.moments_kernel(cs, vx, vy, w, ratio, 0.5, 4.0, 0.01, *alone)
    assert alone[0].any() and alone[3].any()
    for got, want in zip(fused, alone, strict=True):
        np.testing.assert_array_equal(got, want)
    # new weights in some cells: only those are taken again
    cells = np.flatnonzero(np.diff(cs) >= 3)[::5].astype(np.int64)
    w2 = w.copy()
    for c in cells:
        w2[cs[c]] *= np.float32(4.0)
    again = [a.copy() for a in fused]
    K.moments_cells_kernel(cells, cs, vx, vy, w2, ratio, 0.5, 4.0, 0.01, again[0], again[1],
                           again[3])  # fmt: skip
    full = _no_moments()[6:]
    K.moments_kernel(cs, vx, vy, w2, ratio, 0.5, 4.0, 0.01, *full)
    for got, want in zip(again, full, strict=True):
        np.testing.assert_array_equal(got, want)
    assert not np.array_equal(again[0], fused[0])


def test_resample_kernel_matches_twin_and_cell_mass(normals, disk):
    (x, y, vx, vy, w), cs = _sorted_state(seed=9)
    rng = np.random.default_rng(3)
    rho_b = np.where(rng.random(NCELLS) < 0.2, rng.uniform(0, 0.5, NCELLS), 0).astype(np.float32)
    bs = R.allocate_reference(rho_b, 3000, 0.25)
    born = R.birth_reference(
        rho_b, bs, normals, disk, K.stream_key(0, 0, 3), HALF, RES, SIZE, 0.3, 0.3, 8.0, True,
        20.0, np.zeros(NCELLS, np.float32), 1.0, False,
    )  # fmt: skip
    counts = np.diff(cs)
    cid = np.repeat(np.arange(NCELLS), counts)
    ratio = rng.uniform(0.5, 1.5, NCELLS)  # the update's per-cell factor on the weights
    ratio[::5] = 0.0  # cells whose persistent particles carry no weight (births only)
    wr = w.astype(np.float64) * ratio[cid]
    rho_p = np.bincount(cid, weights=wr, minlength=NCELLS).astype(np.float32)
    m_occ = (rho_p + rho_b).astype(np.float32)
    mass = np.zeros(NCELLS, np.float32)
    K.resample_mass_kernel(cs, bs, m_occ, rho_p, mass)
    out_start = R.allocate_reference(mass, 15000, 0.6)
    out = [np.zeros(15000, np.float32) for _ in range(5)]
    key = K.stream_key(0, 0, 5)
    K.resample_kernel(cs, x, y, vx, vy, w, ratio, bs, *born, m_occ, out_start, key, *out, *EMPTY2)
    ref = R.resample_reference(cs, x, y, vx, vy, w, ratio, bs, *born, m_occ, out_start, key)
    for g, r in zip(out, ref, strict=True):
        np.testing.assert_array_equal(g, r)
    # with accelerations: the same particles, persistent ones keep theirs, new-borns get 0
    sacc = K.pack_accel(rng.normal(0, 1, x.size), rng.normal(0, 1, x.size), 4.0)
    outa = [np.zeros(15000, np.float32) for _ in range(5)] + [np.zeros(15000, np.uint32)]
    K.resample_kernel(
        cs, x, y, vx, vy, w, ratio, bs, *born, m_occ, out_start, key, *outa[:5], sacc, outa[5]
    )  # fmt: skip
    refa = R.resample_reference(cs, x, y, vx, vy, w, ratio, bs, *born, m_occ, out_start, key, sacc)
    for g, r in zip(outa, refa, strict=True):
        np.testing.assert_array_equal(g, r)
    for g, r in zip(outa[:5], out, strict=True):
        np.testing.assert_array_equal(g, r)
    newborn = np.isin(outa[0], born[0])
    assert newborn.any() and not outa[5][newborn].any() and outa[5][~newborn].any()

    # a cell whose persistent particles carry no weight resamples its new-born ones only
    zero = np.flatnonzero((ratio == 0) & (counts > 0) & (np.diff(bs) > 0))
    assert zero.size
    for c in zero[:20]:
        got = out[0][out_start[c] : out_start[c + 1]]
        assert np.isin(got, born[0][bs[c] : bs[c + 1]]).all()
    # cell order kept; every cell with particles carries exactly its mass (1e-6)
    cell = R.cell_of(out[0], out[1], HALF, 1 / RES, SIZE)
    assert (np.diff(cell) >= 0).all()
    sums = np.bincount(cell, weights=out[4].astype(np.float64), minlength=NCELLS)
    got = np.diff(out_start) > 0
    np.testing.assert_allclose(sums[got], m_occ[got], atol=1e-6)


def test_free_space_decays_as_alpha_power_k_on_unobserved_cells():
    cfg = FilterConfig.small(size_cells=16, num_persistent=1000, num_birth=100, free_discount=0.8)
    pf = ParticleFilter(cfg)
    pf.place_grid(0.0, 0.0)
    z_occ = np.zeros((16, 16), np.float32)
    z_free = np.full((16, 16), 0.7, np.float32)
    pf.step(z_occ, z_free, 0)
    m0 = pf.m_free.copy()
    vac = np.zeros((16, 16), np.float32)
    for k in range(1, 6):
        pf.place_grid(0.0, 0.0)
        pf.step(vac, vac, k * 200_000)  # 0.2 s per cycle: alpha^(0.2 / 0.1) per cycle
        np.testing.assert_allclose(pf.m_free, m0 * (0.8 ** (2 * k)), rtol=1e-6)


def test_birth_in_a_cell_where_no_particle_was_predicted():
    cfg = FilterConfig.small(size_cells=16, num_persistent=1000, num_birth=100)
    pf = ParticleFilter(cfg)
    pf.place_grid(0.0, 0.0)
    z_occ = np.zeros((16, 16), np.float32)
    z_occ[3, 5] = 0.9
    pf.step(z_occ, np.zeros((16, 16), np.float32), 0)
    # the first cycle has no persistent particles: the whole budget is drawn as new-born
    assert pf.n == 1000 and pf.born_start[-1] == 1000
    c = 3 * 16 + 5
    assert pf.born_start[c + 1] - pf.born_start[c] == 1000
    assert math.isclose(float(pf.m_occ[c]), 0.9, rel_tol=1e-6)
    x, y, _, _, w = pf.particles()
    cells = R.cell_of(x, y, 0.5 * 16 * cfg.resolution_m, 1 / cfg.resolution_m, 16)
    assert (cells == c).all() and math.isclose(float(w.astype(np.float64).sum()), 0.9, rel_tol=1e-6)
    # later cycles draw num_birth
    pf.place_grid(0.0, 0.0)
    pf.step(z_occ, np.zeros((16, 16), np.float32), 50_000)
    assert pf.born_start[-1] == 100


@pytest.mark.parametrize("dt_us", [50_000, 500_000])
def test_birth_probability_is_per_cycle_and_static_births_stay(dt_us):
    # static births only, default process noise: static particles get none and stay in
    # their cell, so m_O,pred is known (the cell was occupied before: the plain split)
    cfg = FilterConfig.small(
        size_cells=16, num_persistent=1000, num_birth=100, birth_narrow_weight=1.0,
        birth_min_occ=0.0,
    )  # fmt: skip
    pf = ParticleFilter(cfg)
    z_occ = np.zeros((16, 16), np.float32)
    z_occ[3, 5] = 0.6
    z_free = np.zeros((16, 16), np.float32)
    for t in (0, dt_us):
        pf.place_grid(0.0, 0.0)
        pf.step(z_occ, z_free, t)
    c = 3 * 16 + 5
    mo, mo_p, rho_b = (float(a[c]) for a in (pf.m_occ, pf.m_occ_pred, pf.rho_b))
    assert 0.0 < mo_p < 1.0
    pb = cfg.birth_prob  # the same at 20 Hz and at 2 Hz
    assert math.isclose(rho_b, mo * pb * (1 - mo_p) / (mo_p + pb * (1 - mo_p)), rel_tol=1e-5)
    x, y, vx, vy, _ = pf.particles()
    assert not vx.any() and not vy.any()  # static births stay exactly static
    # without static particles the same births pick up process noise
    moving = ParticleFilter(dataclasses.replace(cfg, static_particles=False))
    for t in (0, dt_us):
        moving.place_grid(0.0, 0.0)
        moving.step(z_occ, z_free, t)
    _, _, pvx, pvy, _ = moving.persistent()  # the predicted ones (this cycle's births are 0)
    assert pvx.size > 0 and np.hypot(pvx, pvy).min() > 0.0


def test_a_cycle_without_persistent_particles_draws_the_whole_budget():
    cfg = FilterConfig.small(size_cells=16, num_persistent=1000, num_birth=100)
    pf = ParticleFilter(cfg)
    z_occ = np.zeros((16, 16), np.float32)
    z_occ[3, 5] = 0.9
    z_free = np.zeros((16, 16), np.float32)
    for i, ego_x in enumerate((0.0, 0.0, 100.0)):  # the last move leaves every particle behind
        pf.place_grid(ego_x, 0.0)
        pf.step(z_occ, z_free, i * 50_000)
        if i == 1:
            assert pf.born_start[-1] == 100  # persistent particles: num_birth
    assert pf.cell_start[-1] == 0 and pf.born_start[-1] == 1000
    x, y, vx, vy, _ = pf.particles()
    assert pf.n == 1000 and np.unique(np.stack([x, y, vx, vy]), axis=1).shape[1] > 900


def test_births_skip_cells_below_birth_min_occ():
    cfg = FilterConfig.small(size_cells=16, num_persistent=1000, num_birth=100)
    pf = ParticleFilter(cfg)
    pf.place_grid(0.0, 0.0)
    z_occ = np.full((16, 16), 1e-4, np.float32)  # clipped masses everywhere ...
    z_occ[3, 5] = 0.05  # ... weak evidence here (below birth_min_occ = 0.1)
    z_occ[9, 9] = 0.8
    pf.step(z_occ, np.full((16, 16), 1e-4, np.float32), 0)
    born = np.diff(pf.born_start).reshape(16, 16)
    assert born[9, 9] == 1000 and born.sum() == 1000  # every new-born in the one strong cell
    assert pf.rho_b.reshape(16, 16)[3, 5] == 0.0
    np.testing.assert_allclose(pf.m_occ.reshape(16, 16)[3, 5], 0.05, rtol=1e-3)


def test_occupancy_appearing_in_believed_free_space_gets_no_static_births():
    # cell A is seen free for 0.5 s and then occupied (something drove in); cell B is seen
    # for the first time occupied: only B's new-borns may be exactly static
    cfg = FilterConfig.small(
        size_cells=16, num_persistent=4000, num_birth=2000, birth_narrow_weight=0.5
    )
    a, b = 3 * 16 + 5, 9 * 16 + 9
    z_free = np.zeros(16 * 16, np.float32)
    z_free[a] = 0.8
    z_occ = np.zeros(16 * 16, np.float32)
    z_occ[12 * 16 + 2] = 0.9  # some persistent particles elsewhere: births are num_birth
    pf = ParticleFilter(cfg)
    for k in range(10):
        pf.place_grid(0.0, 0.0)
        pf.step(z_occ.reshape(16, 16), z_free.reshape(16, 16), k * 50_000)
    assert pf.m_free[a] > 0.9
    z_occ[a] = z_occ[b] = 0.9
    z_free[a] = 0.0
    pf.place_grid(0.0, 0.0)
    pf.step(z_occ.reshape(16, 16), z_free.reshape(16, 16), 10 * 50_000)
    assert pf.cell_start[-1] > 0 and pf.born_start[-1] == cfg.num_birth
    _, _, bvx, bvy, _ = pf.born()
    static = (bvx == 0) & (bvy == 0)
    in_a = slice(pf.born_start[a], pf.born_start[a + 1])
    in_b = slice(pf.born_start[b], pf.born_start[b + 1])
    assert static[in_b].size > 200 and static[in_a].size > 200
    assert abs(static[in_b].mean() - 0.5) < 0.1
    assert static[in_a].mean() < 0.5 * (1 - 0.9 * 0.9**0.5) + 0.05  # 1 - alpha * m_free
    # without the gate both cells draw the configured share
    off = ParticleFilter(dataclasses.replace(cfg, static_birth_free_gate=False))
    z_occ[a] = z_occ[b] = 0.0
    z_free[a] = 0.8
    for k in range(10):
        off.place_grid(0.0, 0.0)
        off.step(z_occ.reshape(16, 16), z_free.reshape(16, 16), k * 50_000)
    z_occ[a] = z_occ[b] = 0.9
    z_free[a] = 0.0
    off.place_grid(0.0, 0.0)
    off.step(z_occ.reshape(16, 16), z_free.reshape(16, 16), 10 * 50_000)
    _, _, bvx, bvy, _ = off.born()
    static = (bvx == 0) & (bvy == 0)
    assert abs(static[off.born_start[a] : off.born_start[a + 1]].mean() - 0.5) < 0.1


def test_resample_leftover_targets_take_the_last_candidates_acceleration():
    # cells whose candidates carry no weight: every target is "left by rounding" and goes to
    # the last candidate, the persistent one (its acceleration) or the new-born one (0)
    ncells = 3
    cs = np.array([0, 2, 4, 4], np.int64)  # cells 0, 1: two persistent particles each
    bs = np.array([0, 0, 1, 1], np.int64)  # cell 1: one new-born
    f32 = np.float32
    x = np.array([0.1, 0.2, 0.3, 0.4], f32)
    vx = np.array([1, 2, 3, 4], f32)
    w = np.zeros(4, f32)  # no weight: nothing is taken by the walk
    sax = np.array([1, 2, 3, 3.5], f32)
    sacc = K.pack_accel(sax, -sax, 4.0)
    born = [np.array([0.5], f32), np.array([0.0], f32), np.array([5.0], f32),
            np.array([0.0], f32), np.array([0.0], f32)]  # fmt: skip
    m_occ = np.array([0.6, 0.8, 0.0], f32)
    out_start = np.array([0, 3, 5, 5], np.int64)
    out = [np.zeros(5, f32) for _ in range(5)] + [np.zeros(5, np.uint32)]
    key = K.stream_key(0, 0, 5)
    ratio = np.ones(ncells)
    K.resample_kernel(
        cs, x, x, vx, vx, w, ratio, bs, *born, m_occ, out_start, key, *out[:5], sacc, out[5],
    )  # fmt: skip
    ref = R.resample_reference(cs, x, x, vx, vx, w, ratio, bs, *born, m_occ, out_start, key,
                               sacc)  # fmt: skip
    for g, r in zip(out, ref, strict=True):
        np.testing.assert_array_equal(g, r)
    np.testing.assert_array_equal(out[0], np.array([0.2, 0.2, 0.2, 0.5, 0.5], f32))  # the last
    np.testing.assert_array_equal(out[5], [sacc[1]] * 3 + [0, 0])
    ax, ay = K.unpack_accel(out[5], 4.0)
    np.testing.assert_allclose(ax, [2, 2, 2, 0, 0], atol=2e-4)
    np.testing.assert_allclose(ay, [-2, -2, -2, 0, 0], atol=2e-4)


def test_packed_accelerations_round_trip_within_half_a_quantum():
    rng = np.random.default_rng(21)
    ax = rng.uniform(-4.0, 4.0, 20000).astype(np.float32)
    ay = rng.uniform(-4.0, 4.0, 20000).astype(np.float32)
    ax[:4] = [0.0, 4.0, -4.0, 1e-9]
    ay[:4] = [0.0, -4.0, 4.0, -1e-9]
    packed = K.pack_accel(ax, ay, 4.0)
    assert packed.dtype == np.uint32 and packed.shape == (20000,)
    got = K.unpack_accel(packed, 4.0)
    for g, a in zip(got, (ax, ay), strict=True):
        assert np.abs(g - a).max() <= 0.5 * 4.0 / K.ACCEL_QUANTA + 1e-6
    assert packed[0] == 0 and got[0][0] == 0 and got[1][0] == 0  # zero stays exactly zero
    assert got[0][1] == np.float32(4.0) and got[1][1] == np.float32(-4.0)
    # packing what was unpacked gives the same words (an undisturbed a is kept exactly)
    np.testing.assert_array_equal(K.pack_accel(*got, 4.0), packed)


def test_set_particles_zeroes_the_packed_accelerations():
    for model in ("cv", "ca"):
        pf = ParticleFilter(FilterConfig.small(motion_model=model))
        if model == "ca":
            pf._a[:] = K.pack_accel(np.full(pf._a.size, 1.5), np.full(pf._a.size, -1.0), 4.0)
        x = np.linspace(-5, 5, 100).astype(np.float32)
        pf.set_particles(x, x, x, x, np.full(100, 0.01, np.float32))
        ax, ay = pf.accelerations()
        assert ax.shape == ay.shape == ((100,) if model == "ca" else (0,))
        assert not ax.any() and not ay.any()
    with pytest.raises(TypeError, match="uint32"):
        K.unpack_accel(np.zeros(3, np.int32), 4.0)


@pytest.mark.parametrize(
    ("persistent_dynamic", "with_moving"), [(False, False), (True, False), (True, True)]
)
def test_output_kernel_matches_twin(persistent_dynamic, with_moving):
    rng = np.random.default_rng(31)
    n = 5000
    f32 = np.float32
    m_occ = rng.uniform(0, 1, n).astype(f32)
    m_free = (rng.uniform(0, 1, n) * (1 - m_occ)).astype(f32)
    m_free[:50] = 1 - m_occ[:50] + f32(1e-7)  # rounding past 1: unknown clips at 0
    pi = rng.uniform(0, 1, n).astype(f32)
    mean = rng.normal(0, 5, (2, n)).astype(f32)
    cov = rng.uniform(0, 3, (3, n)).astype(f32)
    count = rng.integers(0, 4, n).astype(np.int32)
    rho_p = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(0, 1, n) * m_occ).astype(f32)
    moving = (rng.random(n) < 0.3).astype(np.uint8) if with_moving else np.zeros(0, np.uint8)
    outs = (np.empty((4, n), f32), np.empty((2, n), f32), np.empty((3, n), f32),
            np.empty(n, np.bool_))  # fmt: skip
    args = (m_occ, m_free, pi, mean, cov, count, rho_p, moving, persistent_dynamic)
    K.output_kernel(*args, *outs)
    ref = R.output_reference(*args)
    for got, want in zip(outs, ref, strict=True):
        np.testing.assert_array_equal(got, want)
    assert (outs[0][3] >= 0).all() and outs[3].any() and not outs[3].all()
    # P_D: the dynamic share of the persistent mass (or of all of m_O), all of m_O in the
    # cells found moving; P_S the rest
    want_pd = (rho_p if persistent_dynamic else m_occ) * pi
    if with_moving:
        want_pd = np.where(moving > 0, m_occ, want_pd)
    np.testing.assert_allclose(outs[0][2], want_pd, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(outs[0][1] + outs[0][2], m_occ, rtol=1e-5, atol=1e-7)
