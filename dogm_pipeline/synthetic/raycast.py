"""Ray casting kernels of the synthetic LiDAR: rays against the ground and yaw-rotated boxes.

Box array (K, 10) float64, world frame at a reference time:
    (cx, cy, cz, yaw, length, width, height, vx, vy, yaw_rate), metres, radians, m/s, rad/s;
    a box at time offset dt (s) has centre (cx + vx dt, cy + vy dt, cz) and yaw yaw + yaw_rate dt.
Hit ids: -2 no return, -1 ground, k >= 0 box k. Each numba kernel has a plain-numpy twin.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.synthetic.ground import (
    ground_gradient,
    ray_ground_distance,
    ray_ground_distance_numpy,
)

HIT_NONE = -2
HIT_GROUND = -1
#: Extra radius of the bounding circles used for culling (sensor tilt, rounding), metres.
CULL_MARGIN_M = 0.3


@numba.njit(cache=True)
def ray_box_entry(
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
    cx: float,
    cy: float,
    cz: float,
    yaw: float,
    half_l: float,
    half_w: float,
    half_h: float,
) -> tuple[float, float]:
    """Entry distance of a unit ray into a yaw-rotated box and |cos| of the incidence angle.

    Returns (inf, 0) when the ray misses the box or starts inside it.
    """
    t_near, _, cos_in = ray_box_interval(
        ox, oy, oz, dx, dy, dz, cx, cy, cz, yaw, half_l, half_w, half_h
    )
    return t_near, cos_in


@numba.njit(cache=True)
def ray_box_interval(
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
    cx: float,
    cy: float,
    cz: float,
    yaw: float,
    half_l: float,
    half_w: float,
    half_h: float,
) -> tuple[float, float, float]:
    """(entry, exit, |cos| of the incidence angle) of a unit ray and a yaw-rotated box;
    (inf, inf, 0) when the ray misses the box or starts inside it."""
    c = math.cos(yaw)
    s = math.sin(yaw)
    px = ox - cx
    py = oy - cy
    lox = c * px + s * py
    loy = -s * px + c * py
    loz = oz - cz
    ldx = c * dx + s * dy
    ldy = -s * dx + c * dy
    ldz = dz
    t_near = -math.inf
    t_far = math.inf
    cos_in = 0.0
    for axis in range(3):
        if axis == 0:
            o, d, h = lox, ldx, half_l
        elif axis == 1:
            o, d, h = loy, ldy, half_w
        else:
            o, d, h = loz, ldz, half_h
        if abs(d) < 1e-12:
            if o < -h or o > h:
                return math.inf, math.inf, 0.0
            continue
        t1 = (-h - o) / d
        t2 = (h - o) / d
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > t_near:
            t_near = t1
            cos_in = abs(d)
        if t2 < t_far:
            t_far = t2
        if t_near > t_far:
            return math.inf, math.inf, 0.0
    if t_near <= 0.0:
        return math.inf, math.inf, 0.0
    return t_near, t_far, cos_in


@numba.njit(cache=True)
def porous_uniform(u: float, k: int) -> float:
    """A uniform in (0, 1] for box ``k`` from a ray's uniform ``u`` in (0, 1]: u shifted by
    k times the golden ratio, modulo 1 (boxes along one ray see different depths)."""
    v = u + 0.6180339887498949 * (k + 1)
    v -= math.floor(v)
    return v if v > 0.0 else 1.0


@numba.njit(cache=True)
def cast_sweep_kernel(
    origins: np.ndarray,
    dirs: np.ndarray,
    step_dt_s: np.ndarray,
    boxes: np.ndarray,
    radius_m: np.ndarray,
    ground_params: np.ndarray,
    max_range_m: float,
    cull_beam: int,
    out_range_m: np.ndarray,
    out_hit: np.ndarray,
    out_cos: np.ndarray,
    out_expected: np.ndarray,
    porosity_per_m: np.ndarray,
    porous_u: np.ndarray,
) -> None:
    """Cast (A, B) rays: A azimuth steps fired at step_dt_s (A,) from origins (A, 3).

    A box with ``porosity_per_m`` (K,) float64 k > 0 (vegetation) stops a ray that enters it
    at depth -ln(u) / k into it, or not at all when that lies past its far side; u is
    :func:`porous_uniform` of the ray's uniform ``porous_u`` (A, B) float64 in (0, 1] and
    the box (only read where a box is porous).

    Args:
        origins: (A, 3) float64 world sensor positions per step.
        dirs: (A, B, 3) float64 world unit directions.
        step_dt_s: (A,) float64 firing time of each step minus the box reference time, s.
        boxes: (K, 10) float64, see the module docstring.
        radius_m: (K,) float64 bounding-circle radius of each box over the sweep (culling).
        ground_params: (G, 4) float64 ground.
        max_range_m: returns beyond are dropped.
        cull_beam: beam whose horizontal direction selects the candidate boxes of a step.
        out_range_m: (A, B) float64 distance to the first hit (inf when none).
        out_hit: (A, B) int32 hit id.
        out_cos: (A, B) float64 |cos| of the incidence angle.
        out_expected: (K,) int64, zeroed by the caller: rays that would hit each box if no
            other box were in the way (the denominator of its visibility).
    """
    num_steps = dirs.shape[0]
    num_beams = dirs.shape[1]
    num_boxes = boxes.shape[0]
    cand = np.empty(num_boxes, dtype=np.int64)
    moved = np.empty((num_boxes, 3), dtype=np.float64)
    for a in range(num_steps):
        ox = origins[a, 0]
        oy = origins[a, 1]
        oz = origins[a, 2]
        ux = dirs[a, cull_beam, 0]
        uy = dirs[a, cull_beam, 1]
        un = math.sqrt(ux * ux + uy * uy)
        ux /= un
        uy /= un
        dt = step_dt_s[a]
        n_cand = 0
        for k in range(num_boxes):
            bx = boxes[k, 0] + boxes[k, 7] * dt
            by = boxes[k, 1] + boxes[k, 8] * dt
            rx = bx - ox
            ry = by - oy
            dist = math.sqrt(rx * rx + ry * ry)
            r = radius_m[k]
            if dist - r > max_range_m:
                continue
            if dist > r:
                along = (rx * ux + ry * uy) / dist
                if along <= 0.0 or along * along < 1.0 - (r / dist) ** 2:
                    continue
            cand[n_cand] = k
            moved[n_cand, 0] = bx
            moved[n_cand, 1] = by
            moved[n_cand, 2] = boxes[k, 3] + boxes[k, 9] * dt
            n_cand += 1
        for b in range(num_beams):
            dx = dirs[a, b, 0]
            dy = dirs[a, b, 1]
            dz = dirs[a, b, 2]
            best = ray_ground_distance(ground_params, ox, oy, oz, dx, dy, dz, max_range_m)
            hit = HIT_GROUND if best < math.inf else HIT_NONE
            cos_best = 0.0
            if hit == HIT_GROUND:
                x = ox + best * dx
                y = oy + best * dy
                gx = ground_params[0, 1]
                gy = ground_params[0, 2]
                for g in range(1, ground_params.shape[0]):
                    cc = ground_params[g, 0] * math.cos(
                        ground_params[g, 1] * x + ground_params[g, 2] * y + ground_params[g, 3]
                    )
                    gx += cc * ground_params[g, 1]
                    gy += cc * ground_params[g, 2]
                cos_best = abs(-gx * dx - gy * dy + dz) / math.sqrt(gx * gx + gy * gy + 1.0)
            limit = min(best, max_range_m)
            for i in range(n_cand):
                k = cand[i]
                t, t_out, cs = ray_box_interval(
                    ox,
                    oy,
                    oz,
                    dx,
                    dy,
                    dz,
                    moved[i, 0],
                    moved[i, 1],
                    boxes[k, 2],
                    moved[i, 2],
                    0.5 * boxes[k, 4],
                    0.5 * boxes[k, 5],
                    0.5 * boxes[k, 6],
                )
                if t <= limit:
                    out_expected[k] += 1
                    if porosity_per_m[k] > 0.0:
                        depth = -math.log(porous_uniform(porous_u[a, b], k)) / porosity_per_m[k]
                        t = t + depth if t + depth < t_out else math.inf
                    if t < best:
                        best = t
                        hit = k
                        cos_best = cs
            out_range_m[a, b] = best
            out_hit[a, b] = hit
            out_cos[a, b] = cos_best


def ray_box_entry_numpy(
    origins: NDArray[np.float64], dirs: NDArray[np.float64], boxes: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Plain-numpy twin of :func:`ray_box_entry` for (N, 3) rays against (N, 7) boxes.

    Boxes (cx, cy, cz, yaw, length, width, height); returns (N,) entry distances (inf on a
    miss) and (N,) |cos| of the incidence angle.
    """
    t_near, _, cos_in = ray_box_interval_numpy(origins, dirs, boxes)
    return t_near, cos_in


def ray_box_interval_numpy(
    origins: NDArray[np.float64], dirs: NDArray[np.float64], boxes: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Plain-numpy twin of :func:`ray_box_interval` for (N, 3) rays against (N, 7) boxes:
    (N,) entry and exit distances (inf on a miss) and (N,) |cos| of the incidence angle."""
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    bx = np.asarray(boxes, dtype=np.float64)
    c, s = np.cos(bx[:, 3]), np.sin(bx[:, 3])
    p = o - bx[:, :3]
    lo = np.stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1], p[:, 2]], axis=-1)
    ld = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=-1)
    half = 0.5 * bx[:, 4:7]
    t_near = np.full(len(o), -np.inf)
    t_far = np.full(len(o), np.inf)
    cos_in = np.zeros(len(o))
    miss = np.zeros(len(o), dtype=bool)
    for axis in range(3):
        oa, da, ha = lo[:, axis], ld[:, axis], half[:, axis]
        par = np.abs(da) < 1e-12
        miss |= par & ((oa < -ha) | (oa > ha))
        safe = np.where(par, 1.0, da)
        t1 = np.where(par, -np.inf, (-ha - oa) / safe)
        t2 = np.where(par, np.inf, (ha - oa) / safe)
        lo_t, hi_t = np.minimum(t1, t2), np.maximum(t1, t2)
        better = lo_t > t_near
        cos_in = np.where(better, np.abs(da), cos_in)
        t_near = np.maximum(t_near, lo_t)
        t_far = np.minimum(t_far, hi_t)
    miss |= (t_near > t_far) | (t_near <= 0.0)
    return (
        np.where(miss, np.inf, t_near),
        np.where(miss, np.inf, t_far),
        np.where(miss, 0.0, cos_in),
    )


def cast_sweep_numpy(
    origins: NDArray[np.float64],
    dirs: NDArray[np.float64],
    step_dt_s: NDArray[np.float64],
    boxes: NDArray[np.float64],
    ground_params: NDArray[np.float64],
    max_range_m: float,
    porosity_per_m: NDArray[np.float64] | None = None,
    porous_u: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.float64], NDArray[np.int64]]:
    """Plain-numpy twin of :func:`cast_sweep_kernel` (no culling): every ray against every box.

    Returns (range (A, B), hit (A, B) int32, cos (A, B), expected (K,) int64).
    """
    num_steps, num_beams = dirs.shape[:2]
    o = np.repeat(origins, num_beams, axis=0)
    d = dirs.reshape(-1, 3)
    dt = np.repeat(step_dt_s, num_beams)
    best = ray_ground_distance_numpy(ground_params, o, d, max_range_m)
    hit = np.where(np.isfinite(best), HIT_GROUND, HIT_NONE).astype(np.int32)
    x = o[:, 0] + np.where(np.isfinite(best), best, 0.0) * d[:, 0]
    y = o[:, 1] + np.where(np.isfinite(best), best, 0.0) * d[:, 1]
    gx, gy = ground_gradient(ground_params, x, y)
    cos_best = np.where(
        np.isfinite(best),
        np.abs(-gx * d[:, 0] - gy * d[:, 1] + d[:, 2]) / np.sqrt(gx * gx + gy * gy + 1.0),
        0.0,
    )
    limit = np.minimum(best, max_range_m)
    expected = np.zeros(len(boxes), dtype=np.int64)
    for k in range(len(boxes)):
        moved = np.empty((len(o), 7))
        moved[:, 0] = boxes[k, 0] + boxes[k, 7] * dt
        moved[:, 1] = boxes[k, 1] + boxes[k, 8] * dt
        moved[:, 2] = boxes[k, 2]
        moved[:, 3] = boxes[k, 3] + boxes[k, 9] * dt
        moved[:, 4:7] = boxes[k, 4:7]
        t, t_out, cs = ray_box_interval_numpy(o, d, moved)
        expected[k] = int(np.count_nonzero(t <= limit))
        if porosity_per_m is not None and porous_u is not None and porosity_per_m[k] > 0:
            v = porous_u.reshape(-1) + 0.6180339887498949 * (k + 1)
            v = v - np.floor(v)
            depth = -np.log(np.where(v > 0, v, 1.0)) / porosity_per_m[k]
            t = np.where((t <= limit) & (t + depth < t_out), t + depth, np.inf)
        closer = t < best
        best = np.where(closer, t, best)
        hit = np.where(closer, k, hit).astype(np.int32)
        cos_best = np.where(closer, cs, cos_best)
    shape = (num_steps, num_beams)
    return best.reshape(shape), hit.reshape(shape), cos_best.reshape(shape), expected
