"""Plain-numpy twins of :mod:`dogm_pipeline.filter.sensor_kernels` (for parity tests)."""

from __future__ import annotations

import math
import warnings

import numpy as np


def points_reference(points, ego_from_lidar, rel_from_lidar, ego_box, min_range_m):
    """Returns (rel (N, 3) float64, keep (N,) bool)."""
    p = points[:, :3].astype(np.float64)
    ego = p @ ego_from_lidar[:, :3].T + ego_from_lidar[:, 3]
    rel = p @ rel_from_lidar[:, :3].T + rel_from_lidar[:, 3]
    inside = (
        (ego[:, 0] >= ego_box[0]) & (ego[:, 0] <= ego_box[1])
        & (ego[:, 1] >= ego_box[2]) & (ego[:, 1] <= ego_box[3])
    )  # fmt: skip
    close = p[:, 0] ** 2 + p[:, 1] ** 2 < min_range_m**2
    keep = np.isfinite(rel).all(axis=1) & ~inside & ~close
    return rel, keep


def _neighbourhood(g: np.ndarray) -> np.ndarray:
    """(9, ng, ng) the 3x3 neighbours of every cell, NaN outside."""
    ng = g.shape[0]
    pad = np.full((ng + 2, ng + 2), np.nan)
    pad[1:-1, 1:-1] = g
    return np.stack(
        [pad[1 + di : 1 + di + ng, 1 + dj : 1 + dj + ng] for di in (-1, 0, 1) for dj in (-1, 0, 1)]
    )


def ground_reference(rel, keep, ng, cell_m, percentile, min_points, max_step_m, reject_low=False):
    """Returns the (ng, ng) float64 ground of ground_kernel."""
    half = 0.5 * ng * cell_m
    gi = np.floor((rel[:, 0] + half) / cell_m)
    gj = np.floor((rel[:, 1] + half) / cell_m)
    ok = keep & (gi >= 0) & (gi < ng) & (gj >= 0) & (gj < ng)
    cell = (gi * ng + gj)[ok].astype(np.int64)
    z = rel[ok, 2]
    raw = np.full(ng * ng, np.nan)
    for c in np.unique(cell):
        zs = np.sort(z[cell == c])
        if zs.size >= min_points:
            raw[c] = zs[int(math.floor(percentile / 100.0 * (zs.size - 1) + 0.5))]
    g = raw.reshape(ng, ng)
    if reject_low:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(_neighbourhood(g), axis=0)
        g = np.where(~np.isnan(g) & (g < med - max_step_m), med, g)
    with np.errstate(all="ignore"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            lowest = np.nanmin(_neighbourhood(g), axis=0)
    clean = np.where(~np.isnan(g) & (g > lowest + max_step_m), lowest, g)
    for _ in range(ng):
        nb = _neighbourhood(clean)
        cnt = (~np.isnan(nb)).sum(axis=0)
        s = np.nansum(nb, axis=0)
        fill = np.isnan(clean) & (cnt > 0)
        if not fill.any():
            break
        clean = np.where(fill, s / np.maximum(cnt, 1), clean)
    clean = np.where(np.isnan(clean), 0.0, clean)
    nb = _neighbourhood(clean)
    return np.nansum(nb, axis=0) / (~np.isnan(nb)).sum(axis=0)


def ground_at_reference(ground, cell_m, x, y):
    ng = ground.shape[0]
    half = 0.5 * ng * cell_m
    fi = np.clip((x + half) / cell_m - 0.5, 0.0, ng - 1.0)
    fj = np.clip((y + half) / cell_m - 0.5, 0.0, ng - 1.0)
    i0 = np.minimum(np.floor(fi).astype(np.int64), ng - 2)
    j0 = np.minimum(np.floor(fj).astype(np.int64), ng - 2)
    ti = fi - i0
    tj = fj - j0
    return (
        ground[i0, j0] * (1 - ti) * (1 - tj)
        + ground[i0 + 1, j0] * ti * (1 - tj)
        + ground[i0, j0 + 1] * (1 - ti) * tj
        + ground[i0 + 1, j0 + 1] * ti * tj
    )


def polar_extremes_reference(
    rel, keep, ground, cell_m, min_h, max_h, below_m, az_res_rad, fill_bins, na,
    dr_m=0.1, occ_mass=0.95, sigma_m=0.12, nr=0,
):  # fmt: skip
    """Returns (r_obs (na,), r_gnd (na,)) float64 and, with nr > 0, the (na, nr) float32
    occupied masses of every obstacle return (``occ_polar`` of polar_extremes_kernel)."""
    x, y = rel[keep, 0], rel[keep, 1]
    h = rel[keep, 2] - ground_at_reference(ground, cell_m, x, y)
    a = np.floor((np.arctan2(y, x) + math.pi) / az_res_rad).astype(np.int64) % na
    r = np.sqrt(x * x + y * y)
    used = (h >= -below_m) & (h <= max_h)
    obs = used & (h >= min_h)
    gnd = used & (h < min_h)
    r_obs = np.full(na, np.inf)
    np.minimum.at(r_obs, a[obs], r[obs])
    r_gnd = np.full(na, -1.0)
    np.maximum.at(r_gnd, a[gnd], r[gnd])
    occ_polar = np.zeros((na, nr), np.float32)
    if nr > 0:
        reach = 5.0 * sigma_m
        for ai, ri in zip(a[obs], r[obs], strict=True):
            k = np.arange(max(int(np.floor((ri - reach) / dr_m)), 0), nr)
            d = (k + 0.5) * dr_m - ri
            k, d = k[np.abs(d) < reach], d[np.abs(d) < reach]
            m = (occ_mass * np.exp(-d * d * (0.5 / sigma_m**2))).astype(np.float32)
            occ_polar[ai, k] = np.maximum(occ_polar[ai, k], m)
    if fill_bins > 0:
        empty = ~np.isfinite(r_obs) & (r_gnd < 0)
        so, sg = r_obs.copy(), r_gnd.copy()
        for d in range(1, fill_bins + 1):
            for sh in (d, -d):
                r_obs = np.where(empty, np.minimum(r_obs, np.roll(so, sh)), r_obs)
                r_gnd = np.where(empty, np.maximum(r_gnd, np.roll(sg, sh)), r_gnd)
    if nr > 0:
        return r_obs, r_gnd, occ_polar
    return r_obs, r_gnd


def polar_masses_reference(
    r_obs, r_gnd, nr, dr_m, occ_mass, sigma_m, free_mass, clip, occ_polar=None
):  # fmt: skip
    """Returns (NR, NA, 2) float32; ``occ_polar`` (NA, NR) float32 or None (nearest only)."""
    r = ((np.arange(nr) + 0.5) * dr_m)[:, None]
    ro = r_obs[None, :]
    rg = r_gnd[None, :]
    has_o = np.isfinite(ro)
    d = np.where(has_o, r - np.where(has_o, ro, 0.0), np.inf)
    g = np.where(np.abs(d) < 5 * sigma_m, np.exp(-d * d * (0.5 / sigma_m**2)), 0.0)
    mo = np.where(has_o, occ_mass * g, 0.0)
    if occ_polar is not None and occ_polar.size:
        extra = np.zeros((nr, r_obs.shape[0]))
        n = min(nr, occ_polar.shape[1])
        extra[:n] = occ_polar[:, :n].T.astype(np.float64)
        mo = np.maximum(mo, extra)
    mf = np.where(
        has_o,
        np.where(d < 0, free_mass * (1 - g), 0.0),
        np.where((rg >= 0) & (r <= rg), free_mass, 0.0),
    )
    mo = np.clip(mo, clip, 1 - clip)
    mf = np.maximum(clip, np.minimum(mf, 1 - mo - clip))
    return np.stack([mo, mf], axis=-1).astype(np.float32)


def cartesian_reference(lut, off_r, off_c, polar, h, w):
    """Returns (z_occ, z_free) (h, w) float32."""
    k = lut[off_r : off_r + h, off_c : off_c + w]
    ok = k >= 0
    kk = np.where(ok, k, 0)
    return (
        np.where(ok, polar[kk, 0], 0.0).astype(np.float32),
        np.where(ok, polar[kk, 1], 0.0).astype(np.float32),
    )
