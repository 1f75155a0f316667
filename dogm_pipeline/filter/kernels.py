"""numba kernels of the particle DOGM filter (one cycle = predict, sort, update, birth,
moments, resample). Plain-numpy twins live in :mod:`dogm_pipeline.filter.kernels_reference`.

Conventions shared by every kernel:
    particles: structure of arrays, float32, positions (x, y) in metres relative to the grid
    centre along the world axes, velocities (vx, vy) in m/s in the world frame, weights w;
    cells: flat index ``row * W + col`` of the GridSpec layout (row grows along -x, col
    along -y); ``cell_start`` (ncells + 1,) int32 (or int64) marks each cell's particles in a
    cell-ordered array.

Random numbers are counter based, so no result depends on thread scheduling: a uniform is
a hash of (key, index); normals are read from a fixed table at an offset hashed from
(key, particle block). Only per-particle / per-cell independent work runs in ``prange``;
every floating-point sum is taken in a fixed order (cells sequentially, global scans in
fixed blocks of ``SCAN_BLOCK`` cells), so 1 and 2 threads give bit-identical output.

Hot loops index arrays with ``np.uint64`` indices: numba then drops its negative-index
wrap-around code on every access (measured: 10-30 % of these loops). Only the index is
converted; uint64 never meets int64 in arithmetic (numba would promote that to float64).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dogm_pipeline.filter.rng import (
    _DISK_MASK,
    _M2,
    _TABLE_MASK,
    _hash,
    _uniform,
)
from dogm_pipeline.filter.rng import DISK_TABLE_BITS as DISK_TABLE_BITS
from dogm_pipeline.filter.rng import DISK_TABLE_SIZE as DISK_TABLE_SIZE
from dogm_pipeline.filter.rng import NORMAL_TABLE_BITS as NORMAL_TABLE_BITS
from dogm_pipeline.filter.rng import NORMAL_TABLE_PAD as NORMAL_TABLE_PAD
from dogm_pipeline.filter.rng import NORMAL_TABLE_SIZE as NORMAL_TABLE_SIZE
from dogm_pipeline.filter.rng import counter_uniform_scalar as counter_uniform_scalar
from dogm_pipeline.filter.rng import make_disk_table as make_disk_table
from dogm_pipeline.filter.rng import make_normal_table as make_normal_table
from dogm_pipeline.filter.rng import stream_key as stream_key

#: particles share one hashed table offset per block of this many (4 normals each)
PARTICLE_BLOCK = 16
#: fixed block size of the deterministic scans over cells
SCAN_BLOCK = 4096
#: new-born positions are jittered over [margin, 1 - margin] of their cell
JITTER_MARGIN = 1e-3
JITTER_SPAN = 1.0 - 2.0 * JITTER_MARGIN


@njit(cache=True, inline="always")
def _chunk_blocks(nblocks, ch, nchunks):  # type: ignore[no-untyped-def]
    """Particle blocks [lo, hi) of chunk ``ch``: chunks are whole PARTICLE_BLOCKs."""
    return nblocks * ch // nchunks, nblocks * (ch + 1) // nchunks


@njit(cache=True, inline="always")
def _cell_of(px: float, py: float, half_m: float, inv_res: float, size: int) -> int:
    r = math.floor((half_m - px) * inv_res)
    c = math.floor((half_m - py) * inv_res)
    if r < 0 or r >= size or c < 0 or c >= size:
        return -1
    return int(r) * size + int(c)


@njit(cache=True, inline="always")
def _clamp_norm(a, b, limit2, limit):  # type: ignore[no-untyped-def]
    """The float32 vector (a, b) scaled down to norm ``limit`` when its float32 squared norm
    exceeds ``limit2`` (rare: the scale in float64)."""
    n2 = a * a + b * b
    if n2 > limit2:
        s = limit / math.sqrt(np.float64(n2))
        return np.float32(np.float64(a) * s), np.float32(np.float64(b) * s)
    return a, b


@njit(cache=True, inline="always")
def _place(i, pxf, pyf, x, y, half_m, inv_res, size, cell_out, h):  # type: ignore[no-untyped-def]
    """Predict's last step for particle ``i``: its new position, its new cell (-1 outside the
    grid) and the cell's count in the chunk's histogram ``h``."""
    x[i] = pxf
    y[i] = pyf
    c = _cell_of(float(pxf), float(pyf), half_m, inv_res, size)
    cell_out[i] = c
    if c >= 0:
        h[np.uint64(c)] += 1


#: accelerations are stored as two int16 fixed-point values in one uint32 per particle
#: (ax in element 2i, ay in 2i + 1 of its int16 view): a = q * max_accel / ACCEL_QUANTA. One
#: 4-byte array instead of two float32 ones halves what the acceleration adds to the sort
#: and the resampling traffic; the step, 1.2e-4 m/s^2 at 4 m/s^2, is far below the random
#: walk of any cycle
ACCEL_QUANTA = 32767


def pack_accel(ax: np.ndarray, ay: np.ndarray, max_accel: float) -> np.ndarray:
    """(N,) float32 ax, ay, m/s^2, |a| <= max_accel -> (N,) uint32 packed (rounded half to
    even, as the predict kernel stores them)."""
    inv = np.float32(ACCEL_QUANTA / max_accel)
    q = np.empty((len(ax), 2), np.int16)
    for k, a in enumerate((ax, ay)):
        r = np.rint(np.asarray(a, np.float32) * inv)
        q[:, k] = np.clip(r, -ACCEL_QUANTA, ACCEL_QUANTA).astype(np.int16)
    return q.reshape(-1).view(np.uint32)


def unpack_accel(packed: np.ndarray, max_accel: float) -> tuple[np.ndarray, np.ndarray]:
    """(N,) uint32 packed accelerations -> (ax, ay) (N,) float32, m/s^2."""
    if packed.dtype != np.uint32:
        raise TypeError(f"packed accelerations must be uint32, got {packed.dtype}")
    q = np.ascontiguousarray(packed).view(np.int16).reshape(-1, 2)
    step = np.float32(max_accel / ACCEL_QUANTA)
    return q[:, 0].astype(np.float32) * step, q[:, 1].astype(np.float32) * step


@njit(parallel=True, cache=True)
def predict_kernel(
    x, y, vx, vy, n, shift_x_m, shift_y_m, dt_s, vel_std, pos_corr, pos_std,
    max_speed, keep_static, normals, key, half_m, inv_res, size, cell_out, hist,
    acc, accel_decay, accel_std, max_accel,
):  # fmt: skip
    """Constant velocity + white-acceleration noise, in place on the first ``n`` particles.

    With packed accelerations ``acc`` ((N,) uint32, see ``ACCEL_QUANTA``; empty: constant
    velocity) the motion is constant acceleration: x += a dt^2 / 2 and v += a dt on top of
    the above; then a <- a * ``accel_decay`` + ``accel_std`` * N(0, 1) per axis (a
    Singer-like random walk), clamped to |a| <= ``max_accel`` and stored rounded (without
    noise, rounding stops the decay within about 0.5 / (1 - decay) steps of 0, i.e.
    2.4e-3 m/s^2 at 20 Hz and the default limit: far below the noise of any cycle).

    With ``keep_static``, particles whose velocity is exactly (0, 0) get no noise: they stay
    exactly where and what they are (the static hypothesis of the birth prior).

    Also moves particles into the shifted grid (``shift_*_m``: new centre - old centre,
    metres), writes each particle's new cell (-1 when it left the grid) to ``cell_out`` and
    per-chunk cell histograms to ``hist`` (nchunks, ncells) int32 for the counting sort;
    chunks are whole particle blocks. The weights are not touched: the survival factor is
    applied by :func:`scatter_kernel`, which reads and writes every weight anyway.
    """
    nchunks = hist.shape[0]
    nblocks = (n + PARTICLE_BLOCK - 1) // PARTICLE_BLOCK
    # the state arithmetic is float32 like the state (no float64 round trips: about 25 %
    # of this loop); the new cell is computed in float64 like everywhere else
    sx = np.float32(shift_x_m)
    sy = np.float32(shift_y_m)
    dt = np.float32(dt_s)
    vs = np.float32(vel_std)
    pc = np.float32(pos_corr)
    pp = np.float32(pos_std)
    vmax2 = np.float32(max_speed * max_speed)
    zero = np.float32(0.0)
    one = np.float32(1.0)
    ca = acc.shape[0] > 0
    a16 = acc.view(np.int16)
    hdt2 = np.float32(0.5 * dt_s * dt_s)
    ad = np.float32(accel_decay)
    asd = np.float32(accel_std)
    amax2 = np.float32(max_accel * max_accel)
    astep = np.float32(max_accel / ACCEL_QUANTA)
    ainv = np.float32(ACCEL_QUANTA / max_accel)
    for ch in prange(nchunks):
        blo, bhi = _chunk_blocks(nblocks, ch, nchunks)
        h = hist[ch]
        h[:] = 0
        for b in range(blo, bhi):
            # one hashed table offset per block of particles (L2-resident table)
            base = _hash(key, b) & _TABLE_MASK
            # the acceleration noise (constant acceleration only)
            base2 = _hash(key ^ _M2, b) & _TABLE_MASK if ca else np.uint64(0)
            i0 = b * PARTICLE_BLOCK
            for k in range(min(PARTICLE_BLOCK, n - i0)):
                i = np.uint64(i0 + k)
                ovx = vx[i]
                ovy = vy[i]
                still = keep_static and ovx == zero and ovy == zero
                if still and (not ca or acc[i] == 0):
                    # a static hypothesis (v = 0, and a = 0 with "ca") only moves with the
                    # grid: no noise, velocity and acceleration not stored. About half the
                    # particles, in long runs (cells of static occupancy), so the branch
                    # predicts well; the same values as the general case below (which may
                    # turn a -0.0 velocity into +0.0, nothing else)
                    _place(i, x[i] - sx, y[i] - sy, x, y, half_m, inv_res, size, cell_out, h)
                    continue
                j = base + np.uint64(4 * k)
                # zero velocity with an acceleration ("ca") gets no process noise either
                g = zero if still else one
                n0 = normals[j] * g
                n1 = normals[j + np.uint64(1)] * g
                n2 = normals[j + np.uint64(2)] * g
                n3 = normals[j + np.uint64(3)] * g
                pxf = x[i] - sx + ovx * dt + pc * n0 + pp * n2
                pyf = y[i] - sy + ovy * dt + pc * n1 + pp * n3
                nvx = ovx + vs * n0
                nvy = ovy + vs * n1
                if ca:
                    i2 = np.uint64(2) * i
                    oax = np.float32(a16[i2]) * astep
                    oay = np.float32(a16[i2 + np.uint64(1)]) * astep
                    pxf = pxf + hdt2 * oax
                    pyf = pyf + hdt2 * oay
                    nvx = nvx + dt * oax
                    nvy = nvy + dt * oay
                    j2 = base2 + np.uint64(2 * k)
                    nax = oax * ad + asd * (normals[j2] * g)
                    nay = oay * ad + asd * (normals[j2 + np.uint64(1)] * g)
                    nax, nay = _clamp_norm(nax, nay, amax2, max_accel)
                    a16[i2] = np.int16(np.rint(nax * ainv))
                    a16[i2 + np.uint64(1)] = np.int16(np.rint(nay * ainv))
                nvx, nvy = _clamp_norm(nvx, nvy, vmax2, max_speed)
                vx[i] = nvx
                vy[i] = nvy
                _place(i, pxf, pyf, x, y, half_m, inv_res, size, cell_out, h)


@njit(parallel=True, cache=True)
def sort_offsets_kernel(hist, cell_start, block_tot):
    """Turn per-chunk histograms (nchunks, ncells) into scatter offsets, in place.

    ``cell_start`` (ncells + 1,) int64 receives each cell's first slot; ``block_tot`` is
    scratch of (ceil(ncells / SCAN_BLOCK),) int64. After the call ``hist[ch, c]`` is the slot
    where chunk ``ch`` writes its first particle of cell ``c`` (a stable counting sort).
    """
    nchunks, ncells = hist.shape
    nblocks = block_tot.shape[0]
    for b in prange(nblocks):
        lo = b * SCAN_BLOCK
        hi = min(lo + SCAN_BLOCK, ncells)
        s = 0
        for c in range(lo, hi):
            for ch in range(nchunks):
                s += hist[ch, c]
        block_tot[b] = s
    run = 0
    for b in range(nblocks):
        t = block_tot[b]
        block_tot[b] = run
        run += t
    cell_start[ncells] = run
    for b in prange(nblocks):
        lo = b * SCAN_BLOCK
        hi = min(lo + SCAN_BLOCK, ncells)
        s = block_tot[b]
        for c in range(lo, hi):
            cell_start[c] = s
            for ch in range(nchunks):
                t = hist[ch, c]
                hist[ch, c] = s
                s += t


@njit(parallel=True, cache=True)
def scatter_kernel(
    x, y, vx, vy, w, cell, n, survival, offsets, ox, oy, ovx, ovy, ow, acc, oacc
):  # fmt: skip
    """Stable scatter of the first ``n`` particles into cell order (``offsets`` from
    :func:`sort_offsets_kernel`, consumed); the weights are multiplied by ``survival`` on
    the way (the prediction's factor, float32). Particles with cell -1 are dropped. The
    packed accelerations ``acc`` go along into ``oacc`` unless they are empty."""
    ps = np.float32(survival)
    nchunks = offsets.shape[0]
    ca = acc.shape[0] > 0
    nblocks = (n + PARTICLE_BLOCK - 1) // PARTICLE_BLOCK
    for ch in prange(nchunks):
        blo, bhi = _chunk_blocks(nblocks, ch, nchunks)
        lo = blo * PARTICLE_BLOCK
        hi = min(bhi * PARTICLE_BLOCK, n)
        off = offsets[ch]
        for i in range(np.uint64(lo), np.uint64(hi)):
            c = cell[i]
            if c < 0:
                continue
            cu = np.uint64(c)
            k = off[cu]
            off[cu] = k + 1
            k = np.uint64(k)
            ox[k] = x[i]
            oy[k] = y[i]
            ovx[k] = vx[i]
            ovy[k] = vy[i]
            ow[k] = w[i] * ps
            if ca:
                oacc[k] = acc[i]


@njit(cache=True, inline="always")
def ds_combine(mo_p: float, mf_p: float, mo_z: float, mf_z: float) -> tuple[float, float]:
    """Dempster's rule on the frame {occupied, free}: (m_O, m_F) of prediction (+) measurement."""
    k = mo_p * mf_z + mf_p * mo_z
    norm = 1.0 - k
    if norm <= 1e-12:
        return mo_p, mf_p
    mu_p = 1.0 - mo_p - mf_p
    inv = 1.0 / norm  # one division per cell (this runs on every cell of the grid)
    mo = (mo_p * (1.0 - mf_z) + mu_p * mo_z) * inv
    mf = (mf_p * (1.0 - mo_z) + mu_p * mf_z) * inv
    return mo, mf


@njit(parallel=True, cache=True)
def update_kernel(
    cell_start, w, m_free_prev, z_occ, z_free, alpha, survival, birth_prob, birth_min_occ,
    m_occ_prev, known_mass, m_occ_out, m_free_out, m_occ_pred_out, rho_b_out, rho_p_out,
    ratio_out, with_moments, vx, vy, dyn_speed, maha_sq, cov_floor, mean_out, cov_out,
    count_out, pi_dyn_out,
):  # fmt: skip
    """Occupancy prediction, Dempster update and persistent/new-born split in every cell.

    Every cell is updated, also those where no particle was predicted. Per-cell weight sums
    are float64. The persistent weights are not rewritten: ``ratio_out`` (ncells,) float64
    receives rho_p / sum(w) of each cell (0 without particles), the factor that makes the
    cell's persistent weights sum to rho_p; the moments (where it cancels) and the
    resampling apply it. Cells whose posterior m_occ is below ``birth_min_occ`` get no
    new-born mass: their mass stays with the persistent particles, and a cell without any
    (rho_p = rho_b = 0) reports its m_occ for this cycle only. Grids are flat (ncells,)
    float32.

    With ``m_occ_prev`` (the previous posterior m_occ on the current grid; empty: off) the
    birth probability of a cell is p_B + (1 - p_B) u, u = clip(1 - (m_occ_prev +
    m_free_prev + m_O,pred) / ``known_mass``, 0, 1): 0 where the previous posterior and the
    prediction knew at least ``known_mass`` of the cell, 1 where they knew nothing, and
    there the persistent particles keep m_O times the mass they predicted, no more.

    With ``with_moments`` the cell's velocity moments are taken in the same pass, while its
    particles are in cache (the arguments and outputs of :func:`moments_kernel`, same
    values); the particles' weights must not change after it (or recompute those cells
    with :func:`moments_cells_kernel`).
    """
    ncells = m_free_prev.shape[0]
    first_sight = m_occ_prev.shape[0] > 0
    vmin2 = dyn_speed * dyn_speed
    for c in prange(ncells):
        lo = cell_start[c]
        hi = cell_start[c + 1]
        # the weight sum, and with the moments their sums in the same loop (its sw is the
        # same sum, in the same order)
        z = 0.0
        ax, ay, sw, sx, sy, sxx, syy, sxy, sf = z, z, z, z, z, z, z, z, z
        if with_moments and hi - lo >= 2:
            ax, ay, sw, sx, sy, sxx, syy, sxy, sf = _moment_sums(lo, hi, vx, vy, w, vmin2)
            s = sw
        else:
            s = 0.0
            for k in range(np.uint64(lo), np.uint64(hi)):
                s += float(w[k])
        mo_p = min(s, survival)
        mf_p = min(alpha * float(m_free_prev[c]), 1.0 - mo_p)
        mo, mf = ds_combine(mo_p, mf_p, float(z_occ[c]), float(z_free[c]))
        rho_b = 0.0
        if mo >= birth_min_occ:  # free cells skip the division
            pb = birth_prob
            if first_sight:
                known = float(m_occ_prev[c]) + float(m_free_prev[c]) + mo_p
                pb = birth_prob + (1.0 - birth_prob) * min(max(1.0 - known / known_mass, 0.0), 1.0)
            rho_b = mo * pb * (1.0 - mo_p) / (mo_p + pb * (1.0 - mo_p))
        # a cell without predicted particles carries only its new-born mass (none below
        # birth_min_occ: that little mass is reported in m_occ but no particle keeps it)
        rho_p = max(mo - rho_b, 0.0) if s > 0.0 else 0.0
        ratio_c = rho_p / s if s > 0.0 else 0.0
        ratio_out[c] = ratio_c
        if with_moments:
            count_out[c] = hi - lo
            _store_moments(
                c, hi - lo, ratio_c, ax, ay, sw, sx, sy, sxx, syy, sxy, sf, maha_sq, cov_floor,
                mean_out, cov_out, pi_dyn_out,
            )  # fmt: skip
        m_occ_out[c] = mo
        m_free_out[c] = mf
        m_occ_pred_out[c] = mo_p
        rho_b_out[c] = rho_b
        rho_p_out[c] = rho_p


@njit(parallel=True, cache=True)
def allocate_kernel(mass, total, u0, starts, block_tot):
    """Systematic allocation of ``total`` items over cells in proportion to ``mass``.

    ``starts`` (ncells + 1,) int64: first item of each cell, ``starts[-1] == total`` (0 when
    all mass is 0). Exclusive float64 scan in fixed blocks of SCAN_BLOCK cells.
    """
    ncells = mass.shape[0]
    nblocks = block_tot.shape[0]
    for b in prange(nblocks):
        lo = b * SCAN_BLOCK
        hi = min(lo + SCAN_BLOCK, ncells)
        s = 0.0
        for c in range(lo, hi):
            s += float(mass[c])
        block_tot[b] = s
    run = 0.0
    for b in range(nblocks):
        t = block_tot[b]
        block_tot[b] = run
        run += t
    if run <= 0.0:
        starts[:] = 0
        return
    scale = total / run
    for b in prange(nblocks):
        lo = b * SCAN_BLOCK
        hi = min(lo + SCAN_BLOCK, ncells)
        s = block_tot[b]
        for c in range(lo, hi):
            starts[c] = min(np.int64(math.floor(s * scale + u0)), total)
            s += float(mass[c])
    starts[ncells] = total


@njit(parallel=True, cache=True)
def birth_kernel(
    rho_b, born_start, normals, disk, key, half_m, res_m, size, narrow_weight, narrow_std,
    broad_std, broad_uniform, max_speed, m_free_prev, alpha, free_gate, bx, by, bvx, bvy, bw,
):  # fmt: skip
    """New-born particles: ``born_start[c]..born_start[c+1]`` in cell c, uniformly jittered
    inside the cell, velocity from the narrow/broad mixture prior, weights rho_b / count.

    With ``free_gate`` the narrow component's weight in cell c is scaled by
    1 - min(alpha * m_free_prev[c], 1), one minus the cell's discounted previous free mass:
    occupancy that appears in a cell believed free was brought there by motion."""
    ncells = rho_b.shape[0]
    for c in prange(ncells):
        lo = born_start[c]
        hi = born_start[c + 1]
        if hi <= lo:
            continue
        wc = float(rho_b[c]) / (hi - lo)
        nw = narrow_weight
        if free_gate:
            nw = narrow_weight * (1.0 - min(alpha * float(m_free_prev[c]), 1.0))
        r = c // size
        col = c % size
        for j in range(np.uint64(lo), np.uint64(hi)):
            h = _hash(key, j)
            # jitter inside the cell, 1e-3 cell away from its borders so that the float32
            # position cannot round into the neighbour cell
            u1 = JITTER_MARGIN + JITTER_SPAN * float(h >> np.uint64(40)) * (1.0 / 16777216.0)
            u2 = JITTER_MARGIN + JITTER_SPAN * float((h >> np.uint64(16)) & np.uint64(0xFFFFFF)) * (
                1.0 / 16777216.0
            )
            u3 = float(h & np.uint64(0xFFFF)) * (1.0 / 65536.0)
            h2 = _hash(key ^ _M2, j)
            if u3 < nw:
                t = np.int64(h2 & _TABLE_MASK)
                v0 = narrow_std * float(normals[t])
                v1 = narrow_std * float(normals[t + 1])
            elif broad_uniform:
                # uniform in the disk of radius broad_std, from the table of unit-disk points
                t = np.int64((h2 >> np.uint64(32)) & _DISK_MASK)
                v0 = broad_std * float(disk[t, 0])
                v1 = broad_std * float(disk[t, 1])
            else:
                t = np.int64(h2 & _TABLE_MASK)
                v0 = broad_std * float(normals[t])
                v1 = broad_std * float(normals[t + 1])
            sp2 = v0 * v0 + v1 * v1
            if sp2 > max_speed * max_speed:
                s = max_speed / math.sqrt(sp2)
                v0 *= s
                v1 *= s
            bx[j] = half_m - (r + u1) * res_m
            by[j] = half_m - (col + u2) * res_m
            bvx[j] = v0
            bvy[j] = v1
            bw[j] = wc


@njit(cache=True, inline="always")
def _zero_moments(c, mean_out, cov_out, pi_dyn_out):  # type: ignore[no-untyped-def]
    mean_out[0, c] = 0.0
    mean_out[1, c] = 0.0
    cov_out[0, c] = 0.0
    cov_out[1, c] = 0.0
    cov_out[2, c] = 0.0
    pi_dyn_out[c] = 0.0


@njit(cache=True, inline="always")
def _moment_sums(lo, hi, vx, vy, w, vmin2):  # type: ignore[no-untyped-def]
    """One pass of float64 sums over particles lo..hi (hi > lo) about the first one's
    velocity (shifted data keeps the second moments well conditioned): (ax, ay, sw, sx, sy,
    sxx, syy, sxy, sf), sw the sum of the weights, sf that of the particles faster than
    sqrt(vmin2)."""
    ax = np.float64(vx[lo])  # np.float64: float() of a float32 stays float32 in numba
    ay = np.float64(vy[lo])
    zero = np.float64(0.0)
    sw = zero
    sx = zero
    sy = zero
    sxx = zero
    syy = zero
    sxy = zero
    sf = zero
    for k in range(np.uint64(lo), np.uint64(hi)):
        wk = np.float64(w[k])
        a = np.float64(vx[k])
        b = np.float64(vy[k])
        sf += wk if a * a + b * b > vmin2 else zero  # a select, not a branch
        a -= ax
        b -= ay
        sw += wk
        sx += wk * a
        sy += wk * b
        sxx += wk * a * a
        syy += wk * b * b
        sxy += wk * a * b
    return ax, ay, sw, sx, sy, sxx, syy, sxy, sf


@njit(cache=True, inline="always")
def _store_moments(  # type: ignore[no-untyped-def]
    c, count, ratio_c, ax, ay, sw, sx, sy, sxx, syy, sxy, sf, maha_sq, cov_floor, mean_out,
    cov_out, pi_dyn_out,
):  # fmt: skip
    """Cell ``c``'s moments from the :func:`_moment_sums` of its ``count`` particles: zeros
    with fewer than 2 of them, without persistent weight (``ratio_c`` <= 0) or sw <= 0."""
    if count < 2 or ratio_c <= 0.0 or sw <= 0.0:
        _zero_moments(c, mean_out, cov_out, pi_dyn_out)
        return
    dx = sx / sw
    dy = sy / sw
    cxx = max(sxx / sw - dx * dx, 0.0)
    cyy = max(syy / sw - dy * dy, 0.0)
    cxy = sxy / sw - dx * dy
    mx = ax + dx
    my = ay + dy
    mean_out[0, c] = mx
    mean_out[1, c] = my
    cov_out[0, c] = cxx
    cov_out[1, c] = cyy
    cov_out[2, c] = cxy
    a11 = cxx + cov_floor
    a22 = cyy + cov_floor
    det = a11 * a22 - cxy * cxy
    num = a22 * mx * mx - 2.0 * cxy * mx * my + a11 * my * my
    d2 = num / det if det > 0.0 else (math.inf if num > 0.0 else 0.0)
    pi_dyn_out[c] = sf / sw if d2 >= maha_sq else 0.0


@njit(cache=True, inline="always")
def _cell_moments(  # type: ignore[no-untyped-def]
    c, lo, hi, vx, vy, w, ratio_c, vmin2, maha_sq, cov_floor, mean_out, cov_out, pi_dyn_out
):
    """The velocity moments of cell ``c`` from its particles lo..hi (see
    :func:`moments_kernel`); zeros with < 2 particles or no persistent weight."""
    z = 0.0
    ax, ay, sw, sx, sy, sxx, syy, sxy, sf = z, z, z, z, z, z, z, z, z
    if hi - lo >= 2 and ratio_c > 0.0:  # the sums only where they are used
        ax, ay, sw, sx, sy, sxx, syy, sxy, sf = _moment_sums(lo, hi, vx, vy, w, vmin2)
    _store_moments(
        c, hi - lo, ratio_c, ax, ay, sw, sx, sy, sxx, syy, sxy, sf, maha_sq, cov_floor,
        mean_out, cov_out, pi_dyn_out,
    )  # fmt: skip


@njit(parallel=True, cache=True)
def moments_kernel(
    cell_start, vx, vy, w, ratio, dyn_speed, maha_sq, cov_floor,
    mean_out, cov_out, count_out, pi_dyn_out,
):  # fmt: skip
    """Per-cell velocity moments of the persistent particles (after the weight update).

    ``w`` are the predicted weights; the update's per-cell factor ``ratio`` cancels in every
    moment, so it only marks cells without persistent weight (ratio 0). mean_out (2, ncells)
    world (vx, vy) m/s; cov_out (3, ncells) (var_x, var_y, cov_xy) (m/s)^2, weighted and
    biased; count_out (ncells,) int32; pi_dyn_out (ncells,) the weight
    fraction faster than ``dyn_speed`` when mu^T (Sigma + floor I)^-1 mu >= ``maha_sq``, else
    0. Cells with < 2 particles or zero weight get zeros. :func:`update_kernel` computes the
    same in its own pass over the cells (``with_moments``).
    """
    ncells = count_out.shape[0]
    vmin2 = dyn_speed * dyn_speed
    for c in prange(ncells):
        lo = cell_start[c]
        hi = cell_start[c + 1]
        count_out[c] = hi - lo
        _cell_moments(
            c, lo, hi, vx, vy, w, ratio[c], vmin2, maha_sq, cov_floor, mean_out, cov_out,
            pi_dyn_out,
        )  # fmt: skip


@njit(parallel=True, cache=True)
def moments_cells_kernel(
    cells, cell_start, vx, vy, w, ratio, dyn_speed, maha_sq, cov_floor,
    mean_out, cov_out, pi_dyn_out,
):  # fmt: skip
    """:func:`moments_kernel` again for the flat cell indices ``cells`` (distinct) only: the
    cells whose weights changed after the update (the refutation's)."""
    vmin2 = dyn_speed * dyn_speed
    for i in prange(cells.shape[0]):
        c = cells[i]
        _cell_moments(
            c, cell_start[c], cell_start[c + 1], vx, vy, w, ratio[c], vmin2, maha_sq,
            cov_floor, mean_out, cov_out, pi_dyn_out,
        )  # fmt: skip


@njit(parallel=True, cache=True)
def output_kernel(
    m_occ, m_free, pi_dyn, mean, cov, count, rho_p, moving, persistent_dynamic, states_out,
    vel_out, cov_out, valid_out,
):  # fmt: skip
    """The output grids of a cycle, per cell (CONVENTIONS.md §3), in float64 arithmetic.

    states_out (4, ncells) float32 free, static, dynamic, unknown: m_F, m_O - P_D, P_D,
    clip(1 - m_O - m_F, 0, 1). P_D = m_O pi_dyn, or, with ``persistent_dynamic``, the
    mass that has evidence of motion: min(rho_p, m_O) pi_dyn (the persistent particles,
    which the measurements have tested; the new-born mass, with velocities drawn from the
    prior, counts as static), and m_O in the cells where ``moving`` (ncells,) uint8 is 1
    (regions the refutation found moving, an object-level test that supersedes the cell's
    Mahalanobis gate; empty: none). vel_out (2, ncells) float32 grid channels of a yaw-0
    grid, (along col, along row) = (-vy, -vx) of ``mean`` (2, ncells) world m/s; cov_out
    (3, ncells) (var_u, var_v, cov_uv) = (var_y, var_x, cov_xy) of ``cov``; valid_out
    (ncells,) bool: >= 2 persistent particles with weight (``rho_p`` > 0).
    """
    has_moving = moving.shape[0] > 0
    for c in prange(m_occ.shape[0]):
        mo = np.float64(m_occ[c])
        mf = np.float64(m_free[c])
        pi = np.float64(pi_dyn[c])
        if persistent_dynamic:
            pd = mo if has_moving and moving[c] else min(np.float64(rho_p[c]), mo) * pi
        else:
            pd = mo * pi
        states_out[0, c] = np.float32(mf)
        states_out[1, c] = np.float32(mo - pd)
        states_out[2, c] = np.float32(pd)
        unknown = 1.0 - mo - mf
        states_out[3, c] = np.float32(0.0 if unknown < 0.0 else (1.0 if unknown > 1.0 else unknown))
        vel_out[0, c] = -mean[1, c]
        vel_out[1, c] = -mean[0, c]
        cov_out[0, c] = cov[1, c]
        cov_out[1, c] = cov[0, c]
        cov_out[2, c] = cov[2, c]
        valid_out[c] = count[c] >= 2 and rho_p[c] > 0.0


@njit(parallel=True, cache=True)
def resample_mass_kernel(cell_start, born_start, m_occ, rho_p, mass_out):
    """Mass that drives the allocation of resampled particles: m_occ where the cell has a
    persistent particle with weight (rho_p > 0) or a new-born particle, else 0."""
    ncells = m_occ.shape[0]
    for c in prange(ncells):
        has_p = cell_start[c + 1] > cell_start[c] and rho_p[c] > 0.0
        has_b = born_start[c + 1] > born_start[c]
        mass_out[c] = m_occ[c] if (has_p or has_b) else 0.0


@njit(cache=True, inline="always")
def _put(o, px, py, pvx, pvy, wout, ox, oy, ovx, ovy, ow):  # type: ignore[no-untyped-def]
    """Write one resampled particle to output slot ``o``."""
    ox[o] = px
    oy[o] = py
    ovx[o] = pvx
    ovy[o] = pvy
    ow[o] = wout


@njit(cache=True, inline="always")
def _put_accel(o, k, sacc, oacc):  # type: ignore[no-untyped-def]
    """Packed acceleration of output slot ``o``: persistent candidate ``k``'s (k < 0: a
    new-born, 0)."""
    oacc[o] = sacc[k] if k >= 0 else np.uint32(0)


@njit(cache=True, inline="always")
def _walk(  # type: ignore[no-untyped-def]
    lo, hi, w, scale, x, y, vx, vy, j, cum, u, step, nout, olo, wout, ox, oy, ovx, ovy, ow,
    accel, persistent, sacc, oacc,
):  # fmt: skip
    """The systematic walk of one cell over candidates lo..hi (weights ``w * scale``),
    continuing at output ``j`` with cumulative weight ``cum``; returns the new (j, cum).
    Target j sits at (u + j) * step; a candidate takes every target below its cum. With
    ``accel`` the outputs also get accelerations: the candidate's from ``sacc`` when
    ``persistent``, else 0 (new-born)."""
    target = (u + j) * step
    for k in range(np.uint64(lo), np.uint64(hi)):
        cum += float(w[k]) * scale
        while j < nout and target < cum:
            o = np.uint64(olo + j)
            _put(o, x[k], y[k], vx[k], vy[k], wout, ox, oy, ovx, ovy, ow)
            if accel:
                _put_accel(o, np.int64(k) if persistent else np.int64(-1), sacc, oacc)
            j += 1
            target = (u + j) * step
    return j, cum


@njit(parallel=True, cache=True)
def resample_kernel(
    cell_start, x, y, vx, vy, w, ratio, born_start, bx, by, bvx, bvy, bw, m_occ, out_start,
    key, ox, oy, ovx, ovy, ow, sacc, oacc,
):  # fmt: skip
    """Order-preserving systematic resampling per cell from persistent + new-born particles.

    A non-empty ``sacc`` (packed accelerations of the persistent candidates) is carried
    into ``oacc``; new-born particles get acceleration 0.

    Cell c receives ``out_start[c+1] - out_start[c]`` particles drawn systematically (offset
    hashed from the cell) from its persistent then its new-born particles, in order, so the
    output stays in cell order. Each gets weight m_occ[c] / count. Persistent particle k
    weighs ``w[k] * ratio[c]`` (the update's factor, see :func:`update_kernel`).
    """
    ncells = m_occ.shape[0]
    ca = sacc.shape[0] > 0
    for c in prange(ncells):
        olo = out_start[c]
        ohi = out_start[c + 1]
        nout = ohi - olo
        if nout <= 0:
            continue
        plo = cell_start[c]
        phi = cell_start[c + 1]
        blo = born_start[c]
        bhi = born_start[c + 1]
        rc = float(ratio[c])
        tot = 0.0
        for k in range(np.uint64(plo), np.uint64(phi)):
            tot += float(w[k]) * rc
        for k in range(np.uint64(blo), np.uint64(bhi)):
            tot += float(bw[k])
        wout = float(m_occ[c]) / nout
        step = tot / nout
        u = _uniform(key, c)
        # persistent candidates, then new-born ones, in order (keeps cell order)
        j, cum = _walk(
            plo, phi, w, rc, x, y, vx, vy, 0, 0.0, u, step, nout, olo, wout, ox, oy, ovx, ovy, ow,
            ca, True, sacc, oacc,
        )  # fmt: skip
        j, cum = _walk(
            blo, bhi, bw, 1.0, bx, by, bvx, bvy, j, cum, u, step, nout, olo, wout,
            ox, oy, ovx, ovy, ow, ca, False, sacc, oacc,
        )  # fmt: skip
        # targets left by rounding go to the last candidate
        if j < nout:
            last = np.int64(-1)  # the last candidate: new-born if any, else persistent
            if bhi > blo:
                lx, ly, lvx, lvy = bx[bhi - 1], by[bhi - 1], bvx[bhi - 1], bvy[bhi - 1]
            else:
                lx, ly, lvx, lvy = x[phi - 1], y[phi - 1], vx[phi - 1], vy[phi - 1]
                last = np.int64(phi - 1)
            for jj in range(j, nout):
                o = np.uint64(olo + jj)
                _put(o, lx, ly, lvx, lvy, wout, ox, oy, ovx, ovy, ow)
                if ca:
                    _put_accel(o, last, sacc, oacc)
