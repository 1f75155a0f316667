"""Drivable paths: street-grid routes with circular corners, and speed profiles along them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

PATH_STEP_M = 0.25
SPEED_STEP_S = 0.01
#: An agent counts as halted at a stop this close to it; it creeps at no less than
#: CREEP_SPEED_MPS until then (the braking curve alone would approach it forever).
STOP_REACHED_M = 0.005
CREEP_SPEED_MPS = 0.1

#: Headings of the street grid: east, north, west, south (unit steps of node indices).
_DIRECTIONS = ((1, 0), (0, 1), (-1, 0), (0, -1))


@dataclass(frozen=True, kw_only=True)
class Path:
    """A path sampled every ~0.25 m. All arrays (N,) float64, world frame.

    Attributes:
        x_m, y_m: positions. yaw_rad: heading, unwrapped (continuous). s_m: arc length from
        the start. curvature_per_m: signed curvature d(yaw)/ds (positive to the left).
    """

    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    yaw_rad: NDArray[np.float64]
    s_m: NDArray[np.float64]
    curvature_per_m: NDArray[np.float64]

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def offset(self, left_m: float) -> Path:
        """The path moved sideways by ``left_m`` (positive to the left of travel)."""
        x = self.x_m - left_m * np.sin(self.yaw_rad)
        y = self.y_m + left_m * np.cos(self.yaw_rad)
        seg = np.hypot(np.diff(x), np.diff(y))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        kappa = self.curvature_per_m / np.maximum(1.0 - self.curvature_per_m * left_m, 1e-3)
        return Path(x_m=x, y_m=y, yaw_rad=self.yaw_rad.copy(), s_m=s, curvature_per_m=kappa)


def filleted_path(corners_m: NDArray[np.float64], radius_m: float) -> Path:
    """A path through (K, 2) corner points with circular arcs of ``radius_m`` at each turn."""
    pts = np.asarray(corners_m, dtype=np.float64)
    xs: list[NDArray[np.float64]] = []
    ys: list[NDArray[np.float64]] = []
    yaws: list[NDArray[np.float64]] = []
    kappas: list[NDArray[np.float64]] = []
    cur = pts[0]
    for i in range(1, len(pts) - 1):
        u1 = _unit(pts[i] - pts[i - 1])
        u2 = _unit(pts[i + 1] - pts[i])
        theta = math.atan2(u1[0] * u2[1] - u1[1] * u2[0], float(u1 @ u2))
        if abs(theta) < 1e-9:
            continue
        tangent_m = radius_m * math.tan(abs(theta) / 2.0)
        a = pts[i] - u1 * tangent_m
        b = pts[i] + u2 * tangent_m
        _line(cur, a, xs, ys, yaws, kappas)
        sign = 1.0 if theta > 0 else -1.0
        normal = sign * np.array([-u1[1], u1[0]])
        centre = a + radius_m * normal
        start = math.atan2(a[1] - centre[1], a[0] - centre[0])
        n = max(2, int(math.ceil(abs(theta) * radius_m / PATH_STEP_M)))
        phi = start + np.linspace(0.0, theta, n + 1)[1:]
        xs.append(centre[0] + radius_m * np.cos(phi))
        ys.append(centre[1] + radius_m * np.sin(phi))
        yaw0 = math.atan2(u1[1], u1[0])
        yaws.append(yaw0 + np.linspace(0.0, theta, n + 1)[1:])
        kappas.append(np.full(n, sign / radius_m))
        cur = b
    _line(cur, pts[-1], xs, ys, yaws, kappas)
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    yaw = np.unwrap(np.concatenate(yaws))
    kappa = np.concatenate(kappas)
    seg = np.hypot(np.diff(x), np.diff(y))
    keep = np.concatenate([[True], seg > 1e-9])
    x, y, yaw, kappa = x[keep], y[keep], yaw[keep], kappa[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    return Path(x_m=x, y_m=y, yaw_rad=yaw, s_m=s, curvature_per_m=kappa)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / max(float(np.hypot(v[0], v[1])), 1e-12)


def _line(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    xs: list[NDArray[np.float64]],
    ys: list[NDArray[np.float64]],
    yaws: list[NDArray[np.float64]],
    kappas: list[NDArray[np.float64]],
) -> None:
    length = float(np.hypot(*(b - a)))
    n = max(1, int(math.ceil(length / PATH_STEP_M)))
    f = np.linspace(0.0, 1.0, n + 1) if not xs else np.linspace(0.0, 1.0, n + 1)[1:]
    xs.append(a[0] + f * (b[0] - a[0]))
    ys.append(a[1] + f * (b[1] - a[1]))
    yaw = math.atan2(b[1] - a[1], b[0] - a[0]) if length > 1e-9 else 0.0
    yaws.append(np.full(len(f), yaw))
    kappas.append(np.zeros(len(f)))


def random_route(
    rng: np.random.Generator,
    street_coords_m: NDArray[np.float64],
    start_node: tuple[int, int],
    heading: int,
    start_fraction: float,
    min_length_m: float,
    straight_weight: float = 0.5,
) -> NDArray[np.float64]:
    """(K, 2) corner points of a random walk on the street grid without U-turns.

    The walk starts ``start_fraction`` of the way along the edge from ``start_node`` in
    direction ``heading`` (index into east, north, west, south) and goes on until it is at
    least ``min_length_m`` long. At each node it goes straight with weight
    ``straight_weight`` and turns left or right with weight ``(1 - straight_weight) / 2``.
    """
    n = len(street_coords_m)
    spacing = float(street_coords_m[1] - street_coords_m[0])
    node = start_node
    d = heading
    nxt = (node[0] + _DIRECTIONS[d][0], node[1] + _DIRECTIONS[d][1])
    start = (1.0 - start_fraction) * _xy(street_coords_m, node) + start_fraction * _xy(
        street_coords_m, nxt
    )
    corners = [start, _xy(street_coords_m, nxt)]
    length = (1.0 - start_fraction) * spacing
    node = nxt
    while length < min_length_m:
        options = []
        weights = []
        turn_w = 0.5 * (1.0 - straight_weight)
        for turn, w in ((0, straight_weight), (1, turn_w), (3, turn_w)):  # straight, left, right
            nd = (d + turn) % 4
            cand = (node[0] + _DIRECTIONS[nd][0], node[1] + _DIRECTIONS[nd][1])
            if 0 <= cand[0] < n and 0 <= cand[1] < n:
                options.append(nd)
                weights.append(w)
        p = np.array(weights) / np.sum(weights)
        d = options[int(rng.choice(len(options), p=p))]
        node = (node[0] + _DIRECTIONS[d][0], node[1] + _DIRECTIONS[d][1])
        corners.append(_xy(street_coords_m, node))
        length += spacing
    return np.array(corners, dtype=np.float64)


def _xy(street_coords_m: NDArray[np.float64], node: tuple[int, int]) -> NDArray[np.float64]:
    return np.array([street_coords_m[node[0]], street_coords_m[node[1]]], dtype=np.float64)


@dataclass(frozen=True, kw_only=True)
class SpeedLimits:
    """How an agent drives along its path (m/s, m/s^2, rad/s)."""

    cruise_mps: float
    accel_mps2: float = 1.8
    decel_mps2: float = 2.5
    lateral_accel_mps2: float = 2.0
    max_yaw_rate_rps: float = 0.45


def speed_profile(
    path: Path,
    limits: SpeedLimits,
    stops: list[tuple[float, float]],
    duration_s: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Integrate the motion of an agent along ``path`` with braking, turns and stops.

    Args:
        path: the path.
        limits: speed and acceleration limits.
        stops: (s_m, wait_s) pairs in increasing s: the agent brakes to a halt at s_m and
            waits wait_s seconds.
        duration_s: simulated time from 0.

    Returns:
        t_s (F,), s_m (F,), v_mps (F,) float64 every SPEED_STEP_S; s never exceeds the path.
    """
    kappa = np.abs(path.curvature_per_m)
    with np.errstate(divide="ignore"):
        v_curve = np.minimum(
            np.sqrt(limits.lateral_accel_mps2 / np.maximum(kappa, 1e-9)),
            limits.max_yaw_rate_rps / np.maximum(kappa, 1e-9),
        )
    base = np.minimum(v_curve, limits.cruise_mps)
    base[-1] = 0.0
    stages = []
    for k in range(len(stops) + 1):
        # Stage k: stops before k are served; the agent must halt at stop k.
        lim = base.copy()
        if k < len(stops):
            lim[path.s_m >= stops[k][0]] = 0.0
        stages.append(_brake_backward(lim, path.s_m, limits.decel_mps2))
    n = int(math.ceil(duration_s / SPEED_STEP_S)) + 1
    t = np.arange(n, dtype=np.float64) * SPEED_STEP_S
    s_out = np.zeros(n)
    v_out = np.zeros(n)
    s = 0.0
    v = float(np.interp(0.0, path.s_m, stages[0]))
    stage = 0
    wait_left = -1.0
    for i in range(n):
        s_out[i] = s
        v_out[i] = v
        if stage < len(stops) and s >= stops[stage][0] - STOP_REACHED_M:
            if wait_left < 0.0:
                wait_left = stops[stage][1]
            v = 0.0
            wait_left -= SPEED_STEP_S
            if wait_left <= 0.0:
                stage += 1
                wait_left = -1.0
            continue
        lim_mps = float(np.interp(s, path.s_m, stages[stage]))
        if stage < len(stops):
            lim_mps = max(lim_mps, CREEP_SPEED_MPS)
        v = min(v + limits.accel_mps2 * SPEED_STEP_S, lim_mps)
        s = min(s + v * SPEED_STEP_S, path.length_m)
    return t, s_out, v_out


def sub_path(path: Path, start_m: float) -> Path:
    """The part of ``path`` from arc length ``start_m`` on, with arc length restarting at 0."""
    keep = path.s_m >= start_m
    first = int(np.argmax(keep))
    return Path(
        x_m=path.x_m[first:].copy(),
        y_m=path.y_m[first:].copy(),
        yaw_rad=path.yaw_rad[first:].copy(),
        s_m=path.s_m[first:] - path.s_m[first],
        curvature_per_m=path.curvature_per_m[first:].copy(),
    )


def reversed_path(path: Path) -> Path:
    """``path`` driven the other way (same points, heading turned by pi)."""
    return Path(
        x_m=path.x_m[::-1].copy(),
        y_m=path.y_m[::-1].copy(),
        yaw_rad=path.yaw_rad[::-1] + math.pi,
        s_m=path.s_m[-1] - path.s_m[::-1],
        curvature_per_m=path.curvature_per_m[::-1].copy(),
    )


def _brake_backward(
    limit_mps: NDArray[np.float64], s_m: NDArray[np.float64], decel_mps2: float
) -> NDArray[np.float64]:
    out = limit_mps.copy()
    ds = np.diff(s_m)
    for i in range(len(out) - 2, -1, -1):
        out[i] = min(out[i], math.sqrt(out[i + 1] ** 2 + 2.0 * decel_mps2 * ds[i]))
    return out
