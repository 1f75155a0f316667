"""Plain-numpy twins of :mod:`dogm_pipeline.filter.kernels` (slow; for parity tests).

Each twin takes the same inputs and returns what the kernel writes into its outputs, using
the same counter-based random numbers.
"""

from __future__ import annotations

import numpy as np

from dogm_pipeline.filter.kernels import (
    DISK_TABLE_SIZE,
    JITTER_MARGIN,
    JITTER_SPAN,
    NORMAL_TABLE_SIZE,
    PARTICLE_BLOCK,
    pack_accel,
    unpack_accel,
)

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def mix64(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.uint64).copy()
    with np.errstate(over="ignore"):
        x ^= x >> np.uint64(30)
        x *= _M1
        x ^= x >> np.uint64(27)
        x *= _M2
        x ^= x >> np.uint64(31)
    return x


def counter_hash(key: np.uint64, index: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        return mix64(np.uint64(key) ^ (np.asarray(index).astype(np.uint64) * _GOLDEN))


def counter_uniform(key: np.uint64, index: np.ndarray) -> np.ndarray:
    return (counter_hash(key, index) >> np.uint64(11)).astype(np.float64) / 9007199254740992.0


def cell_of(px: np.ndarray, py: np.ndarray, half_m: float, inv_res: float, size: int) -> np.ndarray:
    r = np.floor((half_m - px.astype(np.float64)) * inv_res)
    c = np.floor((half_m - py.astype(np.float64)) * inv_res)
    ok = (r >= 0) & (r < size) & (c >= 0) & (c < size)
    return np.where(ok, r * size + c, -1).astype(np.int64)


def _clamp_norm_reference(a: np.ndarray, b: np.ndarray, limit: float) -> tuple[np.ndarray, ...]:
    """Float32 vectors (a, b) scaled to norm ``limit`` where their float32 squared norm
    exceeds limit^2 (the scale in float64), like the kernels' _clamp_norm."""
    f32 = np.float32
    n2 = a * a + b * b
    big = n2 > f32(limit * limit)
    s = limit / np.sqrt(np.where(big, n2, f32(1.0)).astype(np.float64))
    return (
        np.where(big, (a.astype(np.float64) * s).astype(f32), a),
        np.where(big, (b.astype(np.float64) * s).astype(f32), b),
    )


def predict_reference(
    x, y, vx, vy, shift_x_m, shift_y_m, dt_s, vel_std, pos_corr, pos_std,
    max_speed, keep_static, normals, key, half_m, inv_res, size,
    acc=None, accel_decay=1.0, accel_std=0.0, max_accel=1.0,
):  # fmt: skip
    """Returns (x, y, vx, vy, cell) after the prediction of every given particle; with
    packed accelerations ``acc`` (constant acceleration; kernels.pack_accel),
    (x, y, vx, vy, cell, acc). (The survival factor of the weights is the scatter's.)"""
    i = np.arange(x.shape[0], dtype=np.int64)
    base = (counter_hash(key, i // PARTICLE_BLOCK) & np.uint64(NORMAL_TABLE_SIZE - 1)).astype(
        np.int64
    )
    j = base + 4 * (i % PARTICLE_BLOCK)
    f32 = np.float32
    n0, n1, n2, n3 = (normals[j + k].astype(f32) for k in range(4))
    ovx = vx.astype(f32)
    ovy = vy.astype(f32)
    if keep_static:
        g = np.where((ovx == 0) & (ovy == 0), f32(0.0), f32(1.0))
        n0, n1, n2, n3 = (a * g for a in (n0, n1, n2, n3))
    # float32 arithmetic in the kernel's order
    px = x.astype(f32) - f32(shift_x_m) + ovx * f32(dt_s) + f32(pos_corr) * n0 + f32(pos_std) * n2
    py = y.astype(f32) - f32(shift_y_m) + ovy * f32(dt_s) + f32(pos_corr) * n1 + f32(pos_std) * n3
    nvx = ovx + f32(vel_std) * n0
    nvy = ovy + f32(vel_std) * n1
    if acc is not None:
        oax, oay = unpack_accel(acc, max_accel)
        hdt2 = f32(0.5 * dt_s * dt_s)
        px = px + hdt2 * oax
        py = py + hdt2 * oay
        nvx = nvx + f32(dt_s) * oax
        nvy = nvy + f32(dt_s) * oay
        base2 = (
            counter_hash(np.uint64(key) ^ _M2, i // PARTICLE_BLOCK)
            & np.uint64(NORMAL_TABLE_SIZE - 1)
        ).astype(np.int64)
        j2 = base2 + 2 * (i % PARTICLE_BLOCK)
        g2 = g if keep_static else f32(1.0)
        m0 = normals[j2].astype(f32) * g2
        m1 = normals[j2 + 1].astype(f32) * g2
        nax = oax * f32(accel_decay) + f32(accel_std) * m0
        nay = oay * f32(accel_decay) + f32(accel_std) * m1
        nax, nay = _clamp_norm_reference(nax, nay, max_accel)
    nvx, nvy = _clamp_norm_reference(nvx, nvy, max_speed)
    cells = cell_of(px, py, half_m, inv_res, size)
    if acc is not None:
        return px, py, nvx, nvy, cells, pack_accel(nax, nay, max_accel)
    return px, py, nvx, nvy, cells


def sort_reference(cell: np.ndarray, ncells: int) -> tuple[np.ndarray, np.ndarray]:
    """Returns (order, cell_start): a stable sort of the particles with cell >= 0."""
    keep = np.flatnonzero(cell >= 0)
    order = keep[np.argsort(cell[keep], kind="stable")]
    counts = np.bincount(cell[keep], minlength=ncells)
    cell_start = np.zeros(ncells + 1, dtype=np.int64)
    np.cumsum(counts, out=cell_start[1:])
    return order, cell_start


def ds_combine_reference(mo_p, mf_p, mo_z, mf_z):
    """Dempster's rule on {occupied, free}, vectorised; float64 arrays."""
    k = mo_p * mf_z + mf_p * mo_z
    norm = 1.0 - k
    mu_p = 1.0 - mo_p - mf_p
    safe = norm > 1e-12
    normd = np.where(safe, norm, 1.0)
    mo = np.where(safe, (mo_p * (1.0 - mf_z) + mu_p * mo_z) / normd, mo_p)
    mf = np.where(safe, (mf_p * (1.0 - mo_z) + mu_p * mf_z) / normd, mf_p)
    return mo, mf


def update_reference(
    cell_start, w, m_free_prev, z_occ, z_free, alpha, survival, birth_prob, birth_min_occ=0.0,
    m_occ_prev=None, known_mass=0.5,
):  # fmt: skip
    """Returns (ratio, m_occ, m_free, m_occ_pred, rho_b, rho_p): ratio (float64) = rho_p / sum
    of the cell's weights (0 without particles), the masses float32 like the kernel."""
    ncells = m_free_prev.shape[0]
    counts = np.diff(cell_start)
    cell_of_particle = np.repeat(np.arange(ncells), counts)
    s = np.bincount(cell_of_particle, weights=w.astype(np.float64), minlength=ncells)
    mo_p = np.minimum(s, survival)
    mf_p = np.minimum(alpha * m_free_prev.astype(np.float64), 1.0 - mo_p)
    mo, mf = ds_combine_reference(mo_p, mf_p, z_occ.astype(np.float64), z_free.astype(np.float64))
    pb = np.full(ncells, birth_prob)
    if m_occ_prev is not None and m_occ_prev.size:
        known = m_occ_prev.astype(np.float64) + m_free_prev.astype(np.float64) + mo_p
        pb = birth_prob + (1.0 - birth_prob) * np.clip(1.0 - known / known_mass, 0.0, 1.0)
    rho_b = mo * pb * (1.0 - mo_p) / (mo_p + pb * (1.0 - mo_p))
    rho_b = np.where(mo >= birth_min_occ, rho_b, 0.0)
    rho_p = np.where(s > 0, np.maximum(mo - rho_b, 0.0), 0.0)
    ratio = np.where(s > 0, rho_p / np.where(s > 0, s, 1.0), 0.0)
    f32 = np.float32
    return (
        ratio,
        mo.astype(f32),
        mf.astype(f32),
        mo_p.astype(f32),
        rho_b.astype(f32),
        rho_p.astype(f32),
    )


def allocate_reference(mass: np.ndarray, total: int, u0: float) -> np.ndarray:
    """Returns starts (ncells + 1,) int64 of a systematic allocation (see allocate_kernel)."""
    m = mass.astype(np.float64)
    excl = np.concatenate([[0.0], np.cumsum(m)])
    tot = excl[-1]
    if tot <= 0:
        return np.zeros(m.shape[0] + 1, dtype=np.int64)
    starts = np.minimum(np.floor(excl * (total / tot) + u0), total).astype(np.int64)
    starts[-1] = total
    return starts


def birth_reference(
    rho_b, born_start, normals, disk, key, half_m, res_m, size, narrow_weight, narrow_std,
    broad_std, broad_uniform, max_speed, m_free_prev, alpha, free_gate,
):  # fmt: skip
    """Returns (bx, by, bvx, bvy, bw) of all new-born particles."""
    counts = np.diff(born_start)
    nb = int(born_start[-1])
    j = np.arange(nb, dtype=np.int64)
    c = np.repeat(np.arange(rho_b.shape[0]), counts)
    h = counter_hash(key, j)
    u1 = JITTER_MARGIN + JITTER_SPAN * ((h >> np.uint64(40)).astype(np.float64) / 16777216.0)
    u2 = JITTER_MARGIN + JITTER_SPAN * (
        ((h >> np.uint64(16)) & np.uint64(0xFFFFFF)).astype(np.float64) / 16777216.0
    )
    u3 = (h & np.uint64(0xFFFF)).astype(np.float64) / 65536.0
    h2 = counter_hash(np.uint64(key) ^ _M2, j)
    t = (h2 & np.uint64(NORMAL_TABLE_SIZE - 1)).astype(np.int64)
    nw = np.full(rho_b.shape[0], float(narrow_weight))
    if free_gate:
        nw = narrow_weight * (1.0 - np.minimum(alpha * m_free_prev.astype(np.float64), 1.0))
    narrow = u3 < nw[c]
    g0 = normals[t].astype(np.float64)
    g1 = normals[t + 1].astype(np.float64)
    if broad_uniform:
        d = ((h2 >> np.uint64(32)) & np.uint64(DISK_TABLE_SIZE - 1)).astype(np.int64)
        b0 = broad_std * disk[d, 0].astype(np.float64)
        b1 = broad_std * disk[d, 1].astype(np.float64)
    else:
        b0, b1 = broad_std * g0, broad_std * g1
    v0 = np.where(narrow, narrow_std * g0, b0)
    v1 = np.where(narrow, narrow_std * g1, b1)
    sp = np.sqrt(v0 * v0 + v1 * v1)
    scale = np.where(sp > max_speed, max_speed / np.maximum(sp, 1e-30), 1.0)
    r = c // size
    col = c % size
    f32 = np.float32
    bx = (half_m - (r + u1) * res_m).astype(f32)
    by = (half_m - (col + u2) * res_m).astype(f32)
    bw = (rho_b.astype(np.float64)[c] / counts[c]).astype(f32)
    return bx, by, (v0 * scale).astype(f32), (v1 * scale).astype(f32), bw


def moments_reference(cell_start, vx, vy, w, ratio, dyn_speed, maha_sq, cov_floor):
    """Returns (mean (2, ncells), cov (3, ncells), count, pi_dyn) as float64 / int arrays
    (two-pass moments with the update's factor ``ratio`` applied to the weights)."""
    ncells = cell_start.shape[0] - 1
    counts = np.diff(cell_start)
    cid = np.repeat(np.arange(ncells), counts)
    wf = w.astype(np.float64) * np.asarray(ratio, np.float64)[cid]
    a = vx.astype(np.float64)
    b = vy.astype(np.float64)
    sw = np.bincount(cid, weights=wf, minlength=ncells)
    ok = (counts >= 2) & (sw > 0)
    swd = np.where(ok, sw, 1.0)
    mx = np.bincount(cid, weights=wf * a, minlength=ncells) / swd
    my = np.bincount(cid, weights=wf * b, minlength=ncells) / swd
    da = a - mx[cid]
    db = b - my[cid]
    cxx = np.bincount(cid, weights=wf * da * da, minlength=ncells) / swd
    cyy = np.bincount(cid, weights=wf * db * db, minlength=ncells) / swd
    cxy = np.bincount(cid, weights=wf * da * db, minlength=ncells) / swd
    fast = (a * a + b * b) > dyn_speed * dyn_speed
    sf = np.bincount(cid, weights=wf * fast, minlength=ncells) / swd
    a11 = cxx + cov_floor
    a22 = cyy + cov_floor
    det = a11 * a22 - cxy * cxy
    d2 = (a22 * mx * mx - 2 * cxy * mx * my + a11 * my * my) / np.where(det > 0, det, 1.0)
    pi = np.where(d2 >= maha_sq, sf, 0.0)
    mean = np.where(ok, np.stack([mx, my]), 0.0)
    cov = np.where(ok, np.stack([cxx, cyy, cxy]), 0.0)
    return mean, cov, counts, np.where(ok, pi, 0.0)


def resample_reference(
    cell_start, x, y, vx, vy, w, ratio, born_start, bx, by, bvx, bvy, bw, m_occ, out_start, key,
    sacc=None,
):  # fmt: skip
    """Returns (x, y, vx, vy, w) of the resampled particles, cell by cell; with the persistent
    particles' packed accelerations ``sacc`` also acc (new-born: 0)."""
    outs: list[list[np.ndarray]] = [[], [], [], [], [], []]
    ncells = m_occ.shape[0]
    for c in np.flatnonzero(np.diff(out_start) > 0):
        nout = int(out_start[c + 1] - out_start[c])
        p = slice(cell_start[c], cell_start[c + 1])
        b = slice(born_start[c], born_start[c + 1])
        cw = np.concatenate([w[p].astype(np.float64) * float(ratio[c]), bw[b].astype(np.float64)])
        cand = [np.concatenate([x[p], bx[b]]), np.concatenate([y[p], by[b]]),
                np.concatenate([vx[p], bvx[b]]), np.concatenate([vy[p], bvy[b]])]  # fmt: skip
        if sacc is not None:
            cand.append(np.concatenate([sacc[p], np.zeros(b.stop - b.start, np.uint32)]))
        tot = 0.0
        for v in cw:  # same summation order as the kernel
            tot += float(v)
        step = tot / nout
        u = float(counter_uniform(key, np.array([c]))[0])
        targets = (u + np.arange(nout)) * step
        cum = np.cumsum(cw)
        cum[-1] = np.inf
        idx = np.searchsorted(cum, targets, side="right")
        for k in range(4):
            outs[k].append(cand[k][idx])
        outs[4].append(np.full(nout, np.float32(float(m_occ[c]) / nout), dtype=np.float32))
        if sacc is not None:
            outs[5].append(cand[4][idx])
    del ncells
    nres = 5 if sacc is None else 6
    if not outs[0]:
        empty = [np.zeros(0, np.float32) for _ in range(5)] + [np.zeros(0, np.uint32)]
        return tuple(empty[:nres])
    return tuple(np.concatenate(o) for o in outs[:nres])


def output_reference(  # type: ignore[no-untyped-def]
    m_occ, m_free, pi_dyn, mean, cov, count, rho_p, moving, persistent_dynamic
):
    """(states (4, n), velocity (2, n), velocity_cov (3, n), valid (n,)) of output_kernel."""
    mo = m_occ.astype(np.float64)
    mf = m_free.astype(np.float64)
    pi = pi_dyn.astype(np.float64)
    if persistent_dynamic:
        pd = np.minimum(rho_p.astype(np.float64), mo) * pi
        if moving.size:
            pd = np.where(moving > 0, mo, pd)
    else:
        pd = mo * pi
    states = np.empty((4, mo.shape[0]), np.float32)
    states[0] = mf
    states[1] = mo - pd
    states[2] = pd
    states[3] = np.clip(1.0 - mo - mf, 0.0, 1.0)
    velocity = np.stack([-mean[1], -mean[0]]).astype(np.float32)
    velocity_cov = np.stack([cov[1], cov[0], cov[2]]).astype(np.float32)
    return states, velocity, velocity_cov, (count >= 2) & (rho_p > 0)
