"""numba kernels of the inverse sensor model (LiDAR points -> m_occ, m_free per cell).

Frames: "rel" is the world-aligned frame centred on the virtual sensor (a grid-cell corner
next to the LiDAR), z relative to the ego origin (on the ground for nuScenes). Plain-numpy
twins live in :mod:`dogm_pipeline.filter.sensor_kernels_reference`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def points_kernel(points, ego_from_lidar, rel_from_lidar, ego_box, min_range_m, out_rel, keep):
    """Transform (N, >=3) float32 sensor-frame points; drop ego-vehicle and too-close returns.

    ego_from_lidar, rel_from_lidar: (3, 4) float64. ego_box: (4,) x_min, x_max, y_min, y_max
    in the ego frame. Writes out_rel (N, 3) float64 and keep (N,) bool.
    """
    n = points.shape[0]
    for i in range(n):
        px = float(points[i, 0])
        py = float(points[i, 1])
        pz = float(points[i, 2])
        ex = (
            ego_from_lidar[0, 0] * px
            + ego_from_lidar[0, 1] * py
            + ego_from_lidar[0, 2] * pz
            + ego_from_lidar[0, 3]
        )
        ey = (
            ego_from_lidar[1, 0] * px
            + ego_from_lidar[1, 1] * py
            + ego_from_lidar[1, 2] * pz
            + ego_from_lidar[1, 3]
        )
        for k in range(3):
            out_rel[i, k] = (
                rel_from_lidar[k, 0] * px
                + rel_from_lidar[k, 1] * py
                + rel_from_lidar[k, 2] * pz
                + rel_from_lidar[k, 3]
            )
        inside = ego_box[0] <= ex <= ego_box[1] and ego_box[2] <= ey <= ego_box[3]
        close = px * px + py * py < min_range_m * min_range_m
        ok = (
            math.isfinite(out_rel[i, 0])
            and math.isfinite(out_rel[i, 1])
            and math.isfinite(out_rel[i, 2])
        )
        keep[i] = ok and not inside and not close


@njit(parallel=True, cache=True)
def ground_kernel(rel, keep, ng, cell_m, percentile, min_points, max_step_m, reject_low, ground):
    """Coarse ground height (ng, ng) float64 around the virtual sensor (cell (i, j) covers
    x in [-ng/2 + i, ...) * cell_m, y likewise): the ``percentile`` of z per cell with at least
    ``min_points`` points; with ``reject_low``, cells more than ``max_step_m`` below the median
    of their 3x3 neighbourhood (below-ground returns: reflections) take that median; then
    cells far above their neighbourhood's lowest are replaced by it, empty cells filled from
    neighbours (0 where nothing is known), then a 3x3 mean."""
    n = rel.shape[0]
    half = 0.5 * ng * cell_m
    ncell = ng * ng
    cidx = np.full(n, -1, np.int64)
    counts = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        if not keep[i]:
            continue
        gi = math.floor((rel[i, 0] + half) / cell_m)
        gj = math.floor((rel[i, 1] + half) / cell_m)
        if 0 <= gi < ng and 0 <= gj < ng:
            c = gi * ng + gj
            cidx[i] = c
            counts[c + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    zs = np.empty(counts[ncell], np.float64)
    fill = counts[:ncell].copy()
    for i in range(n):
        c = cidx[i]
        if c >= 0:
            zs[fill[c]] = rel[i, 2]
            fill[c] += 1
    raw = np.full(ncell, np.nan)
    for c in prange(ncell):  # cells apart: the same values on any thread count
        lo = counts[c]
        hi = counts[c + 1]
        if hi - lo >= min_points:
            k = int(math.floor(percentile / 100.0 * (hi - lo - 1) + 0.5))
            # the k-th smallest by selection, not a sort: the same value, O(n) (a full
            # sort per cell was two thirds of this kernel: cells near the sensor hold
            # thousands of returns)
            raw[c] = np.partition(zs[lo:hi], k)[k]
    g = raw.reshape(ng, ng)
    if reject_low:
        # a low outlier would otherwise become the "lowest" of its 8 neighbours below
        low = g.copy()
        nb = np.empty(9, np.float64)
        for i in range(ng):
            for j in range(ng):
                if math.isnan(g[i, j]):
                    continue
                m = 0
                for di in range(-1, 2):
                    for dj in range(-1, 2):
                        a = i + di
                        b = j + dj
                        if 0 <= a < ng and 0 <= b < ng and not math.isnan(g[a, b]):
                            nb[m] = g[a, b]
                            m += 1
                srt = np.sort(nb[:m])
                med = 0.5 * (srt[(m - 1) // 2] + srt[m // 2])
                if g[i, j] < med - max_step_m:
                    low[i, j] = med
        g = low
    clean = g.copy()
    for i in range(ng):
        for j in range(ng):
            if math.isnan(g[i, j]):
                continue
            lowest = g[i, j]
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    a = i + di
                    b = j + dj
                    if 0 <= a < ng and 0 <= b < ng and not math.isnan(g[a, b]):
                        lowest = min(lowest, g[a, b])
            if g[i, j] > lowest + max_step_m:
                clean[i, j] = lowest
    for _ in range(ng):
        changed = False
        nxt = clean.copy()
        for i in range(ng):
            for j in range(ng):
                if not math.isnan(clean[i, j]):
                    continue
                s = 0.0
                m = 0
                for di in range(-1, 2):
                    for dj in range(-1, 2):
                        a = i + di
                        b = j + dj
                        if 0 <= a < ng and 0 <= b < ng and not math.isnan(clean[a, b]):
                            s += clean[a, b]
                            m += 1
                if m > 0:
                    nxt[i, j] = s / m
                    changed = True
        clean = nxt
        if not changed:
            break
    for i in range(ng):
        for j in range(ng):
            if math.isnan(clean[i, j]):
                clean[i, j] = 0.0
    for i in range(ng):
        for j in range(ng):
            s = 0.0
            m = 0
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    a = i + di
                    b = j + dj
                    if 0 <= a < ng and 0 <= b < ng:
                        s += clean[a, b]
                        m += 1
            ground[i, j] = s / m


@njit(cache=True, inline="always")
def _ground_at(ground, ng, cell_m, x, y):
    half = 0.5 * ng * cell_m
    fi = (x + half) / cell_m - 0.5
    fj = (y + half) / cell_m - 0.5
    fi = min(max(fi, 0.0), ng - 1.0)
    fj = min(max(fj, 0.0), ng - 1.0)
    i0 = min(int(math.floor(fi)), ng - 2) if ng > 1 else 0
    j0 = min(int(math.floor(fj)), ng - 2) if ng > 1 else 0
    if ng == 1:
        return ground[0, 0]
    ti = fi - i0
    tj = fj - j0
    return (
        ground[i0, j0] * (1 - ti) * (1 - tj)
        + ground[i0 + 1, j0] * ti * (1 - tj)
        + ground[i0, j0 + 1] * (1 - ti) * tj
        + ground[i0 + 1, j0 + 1] * ti * tj
    )


#: chunks of points of polar_extremes_kernel (a constant: a thread count read inside a
#: kernel would keep numba from caching it)
EXTREMES_CHUNKS = 8


@njit(parallel=True, cache=True)
def polar_extremes_kernel(
    rel, keep, ground, cell_m, min_h, max_h, below_m, az_res_rad, fill_bins, r_obs, r_gnd,
    dr_m, occ_mass, sigma_m, occ_polar,
):  # fmt: skip
    """Per azimuth bin (NA,) float64: nearest obstacle range r_obs (inf: none) and farthest
    ground range r_gnd (-1: none), horizontal metres from the virtual sensor. Obstacles are
    points ``min_h``..``max_h`` above the local ground; bins without any return borrow the
    extremes of up to ``fill_bins`` neighbours on each side.

    ``occ_polar`` (NA, NR) float32, unless empty: the occupied mass of every obstacle return,
    not only the nearest: range bin k (centre (k + 0.5) * ``dr_m``) of azimuth bin a gets
    the largest ``occ_mass`` * exp(-d^2 / (2 ``sigma_m``^2)) over the returns of the bin at
    a range distance |d| < 5 sigma (0 elsewhere).

    The points run in up to EXTREMES_CHUNKS chunks (spread over the threads; one with
    ``occ_polar``), each into its own extremes, merged by min / max: exact and independent
    of the order, so any thread count gives the same bits."""
    na = r_obs.shape[0]
    ng = ground.shape[0]
    multi = occ_polar.shape[0] > 0
    nr = occ_polar.shape[1]
    inv2s2 = 0.5 / (sigma_m * sigma_m)
    reach = 5.0 * sigma_m
    n = rel.shape[0]
    # with the every-return grid one chunk, which writes occ_polar itself: a grid per chunk
    # would be NA x NR each (3.5 MB at the default config) to zero and merge every sweep
    nch = 1 if multi else max(1, min(EXTREMES_CHUNKS, n // 4096))
    ro = np.full((nch, na), math.inf)
    rg = np.full((nch, na), -1.0)
    if multi:
        occ_polar[:] = 0.0
    op = occ_polar.reshape((1, na, nr))  # chunk 0's view (empty without the grid)
    for ch in prange(nch):
        for i in range(n * ch // nch, n * (ch + 1) // nch):
            if not keep[i]:
                continue
            x = rel[i, 0]
            y = rel[i, 1]
            h = rel[i, 2] - _ground_at(ground, ng, cell_m, x, y)
            if h < -below_m or h > max_h:
                continue
            a = int(math.floor((math.atan2(y, x) + math.pi) / az_res_rad)) % na
            r = math.sqrt(x * x + y * y)
            if h >= min_h:
                if r < ro[ch, a]:
                    ro[ch, a] = r
                if multi:
                    k0 = max(int(math.floor((r - reach) / dr_m)), 0)
                    k1 = min(int(math.floor((r + reach) / dr_m)), nr - 1)
                    for k in range(k0, k1 + 1):
                        d = (k + 0.5) * dr_m - r
                        if abs(d) < reach:
                            m = np.float32(occ_mass * math.exp(-d * d * inv2s2))
                            if m > op[ch, a, k]:
                                op[ch, a, k] = m
            elif r > rg[ch, a]:
                rg[ch, a] = r
    for a in prange(na):
        lo = math.inf
        hi = -1.0
        for ch in range(nch):
            lo = min(lo, ro[ch, a])
            hi = max(hi, rg[ch, a])
        r_obs[a] = lo
        r_gnd[a] = hi
    if fill_bins > 0:
        src_o = r_obs.copy()
        src_g = r_gnd.copy()
        for a in range(na):
            if src_o[a] < math.inf or src_g[a] >= 0.0:
                continue
            for d in range(1, fill_bins + 1):
                for b in ((a - d) % na, (a + d) % na):
                    r_obs[a] = min(r_obs[a], src_o[b])
                    r_gnd[a] = max(r_gnd[a], src_g[b])


@njit(cache=True, inline="always")
def _bin_masses(k, a, r_obs, r_gnd, dr_m, occ_mass, inv2s2, reach, free_mass, clip, occ_polar):  # type: ignore[no-untyped-def]
    """(m_occ, m_free) of polar bin (range bin k, azimuth bin a): the Gaussian around the
    nearest obstacle (with a non-empty ``occ_polar`` (NA, NR), the largest of it and
    ``occ_polar[a, k]``), free before the nearest obstacle or up to the farthest ground
    return, clipped."""
    r = (k + 0.5) * dr_m
    ro = r_obs[a]
    mo = 0.0
    mf = 0.0
    if ro < math.inf:
        d = r - ro
        g = math.exp(-d * d * inv2s2) if abs(d) < reach else 0.0
        mo = occ_mass * g
        if r < ro:
            mf = free_mass * (1.0 - g)
    elif r_gnd[a] >= 0.0 and r <= r_gnd[a]:
        mf = free_mass
    if occ_polar.shape[0] > 0 and k < occ_polar.shape[1]:
        mo = max(mo, float(occ_polar[a, k]))
    mo = min(max(mo, clip), 1.0 - clip)
    mf = max(clip, min(mf, 1.0 - mo - clip))
    return mo, mf


@njit(parallel=True, cache=True)
def polar_masses_kernel(
    r_obs, r_gnd, dr_m, occ_mass, sigma_m, free_mass, clip, occ_polar, out
):  # fmt: skip
    """(NR, NA, 2) float32 (m_occ, m_free) of the polar bins; range bin k has its centre at
    (k + 0.5) * dr_m. The Gaussian is evaluated within 5 sigma (exp(-12.5) ~ 4e-6 beyond).
    ``occ_polar``: the occupied masses of every obstacle return (polar_extremes_kernel) or
    empty (the nearest obstacle only)."""
    nr, na, _ = out.shape
    inv2s2 = 0.5 / (sigma_m * sigma_m)
    reach = 5.0 * sigma_m
    for k in prange(nr):
        for a in range(na):
            mo, mf = _bin_masses(
                k, a, r_obs, r_gnd, dr_m, occ_mass, inv2s2, reach, free_mass, clip, occ_polar
            )
            out[k, a, 0] = mo
            out[k, a, 1] = mf


@njit(parallel=True, cache=True)
def cartesian_kernel(lut, off_r, off_c, polar, z_occ, z_free):
    """Gather polar masses into the (H, W) grid through the lookup table.

    lut (S, S) int32: flat polar bin (k * NA + a) of each LUT cell (-1: out of range); grid
    cell (r, c) reads lut[r + off_r, c + off_c]. polar: (NR * NA, 2) float32.
    """
    h, w = z_occ.shape
    for r in prange(h):
        for c in range(w):
            k = lut[r + off_r, c + off_c]
            if k >= 0:
                z_occ[r, c] = polar[k, 0]
                z_free[r, c] = polar[k, 1]
            else:
                z_occ[r, c] = 0.0
                z_free[r, c] = 0.0


@njit(parallel=True, cache=True)
def polar_grid_kernel(
    lut_range, lut_az, off_r, off_c, r_obs, r_gnd, dr_m, occ_mass, sigma_m, free_mass, clip,
    occ_polar, z_occ, z_free,
):  # fmt: skip
    """polar_masses_kernel + cartesian_kernel in one pass: each grid cell evaluates the
    masses of its polar bin (lookup tables lut_range / lut_az (S, S) int32, -1 out of range)
    from the per-azimuth extremes (and ``occ_polar``, see polar_masses_kernel), without
    materialising the polar grid of both masses."""
    h, w = z_occ.shape
    inv2s2 = 0.5 / (sigma_m * sigma_m)
    reach = 5.0 * sigma_m
    for r in prange(h):
        for c in range(w):
            k = lut_range[r + off_r, c + off_c]
            if k >= 0:
                a = lut_az[r + off_r, c + off_c]
                mo, mf = _bin_masses(
                    k, a, r_obs, r_gnd, dr_m, occ_mass, inv2s2, reach, free_mass, clip, occ_polar
                )
                z_occ[r, c] = mo
                z_free[r, c] = mf
            else:
                z_occ[r, c] = 0.0
                z_free[r, c] = 0.0
