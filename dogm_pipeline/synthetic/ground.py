"""The ground of a synthetic world: a gentle tilted plane plus a few long sine undulations.

``ground_params`` is a (K + 1, 4) float64 array:
    row 0: (z0_m, slope_x, slope_y, 0), the plane z0 + slope_x * x + slope_y * y;
    rows 1..K: (amplitude_m, kx_rad_per_m, ky_rad_per_m, phase_rad), each adding
    amplitude * sin(kx * x + ky * y + phase).
World x, y in metres. The same array is stored in every truth file as ``ground_params``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray


def make_ground_params(rng: np.random.Generator) -> NDArray[np.float64]:
    """(4, 4) float64 ground parameters: slopes <= 0.6 %, 3 undulations of 0.1-0.3 m.

    The steepest gradient stays below ~2.5 %, so every LiDAR beam at or below -2.6 deg meets the
    ground in front of the sensor.
    """
    params = np.zeros((4, 4), dtype=np.float64)
    params[0, 0] = 0.0
    params[0, 1:3] = rng.uniform(-0.006, 0.006, size=2)
    for k in range(1, 4):
        wavelength_m = rng.uniform(60.0, 160.0)
        direction_rad = rng.uniform(0.0, 2.0 * math.pi)
        wavenumber = 2.0 * math.pi / wavelength_m
        params[k, 0] = rng.uniform(0.1, 0.3)
        params[k, 1] = wavenumber * math.cos(direction_rad)
        params[k, 2] = wavenumber * math.sin(direction_rad)
        params[k, 3] = rng.uniform(0.0, 2.0 * math.pi)
    return params


def ground_height_m(
    ground_params: NDArray[np.float64], x_m: ArrayLike, y_m: ArrayLike
) -> NDArray[np.float64]:
    """Ground height z(x, y) in metres (world frame) for arrays of world x, y (broadcast)."""
    x = np.asarray(x_m, dtype=np.float64)
    y = np.asarray(y_m, dtype=np.float64)
    p = np.asarray(ground_params, dtype=np.float64)
    z = p[0, 0] + p[0, 1] * x + p[0, 2] * y
    for k in range(1, p.shape[0]):
        z = z + p[k, 0] * np.sin(p[k, 1] * x + p[k, 2] * y + p[k, 3])
    return np.asarray(z, dtype=np.float64)


def ground_gradient(
    ground_params: NDArray[np.float64], x_m: ArrayLike, y_m: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(dz/dx, dz/dy), dimensionless, at world x, y (broadcast)."""
    x = np.asarray(x_m, dtype=np.float64)
    y = np.asarray(y_m, dtype=np.float64)
    p = np.asarray(ground_params, dtype=np.float64)
    gx = np.full(np.broadcast(x, y).shape, p[0, 1])
    gy = np.full(np.broadcast(x, y).shape, p[0, 2])
    for k in range(1, p.shape[0]):
        c = p[k, 0] * np.cos(p[k, 1] * x + p[k, 2] * y + p[k, 3])
        gx = gx + c * p[k, 1]
        gy = gy + c * p[k, 2]
    return gx, gy


@numba.njit(cache=True)
def ground_height_scalar(ground_params: np.ndarray, x: float, y: float) -> float:
    """numba twin of :func:`ground_height_m` for one point."""
    z = ground_params[0, 0] + ground_params[0, 1] * x + ground_params[0, 2] * y
    for k in range(1, ground_params.shape[0]):
        z += ground_params[k, 0] * math.sin(
            ground_params[k, 1] * x + ground_params[k, 2] * y + ground_params[k, 3]
        )
    return z


@numba.njit(cache=True)
def ray_ground_distance(
    ground_params: np.ndarray,
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
    max_distance: float,
) -> float:
    """Distance along a unit ray to the ground, or inf when it does not meet it within range.

    Newton's method on f(t) = oz + t dz - z(ox + t dx, oy + t dy), started from the tangent
    plane under the origin; the ground's gradient is small, so it converges in a few steps.
    """
    f0 = oz - ground_height_scalar(ground_params, ox, oy)
    if f0 <= 0.0 or dz >= 0.0:
        return math.inf
    t = f0 / -dz
    if t > 4.0 * max_distance:
        return math.inf
    for _ in range(12):
        x = ox + t * dx
        y = oy + t * dy
        g = ground_params[0, 0] + ground_params[0, 1] * x + ground_params[0, 2] * y
        gx = ground_params[0, 1]
        gy = ground_params[0, 2]
        for k in range(1, ground_params.shape[0]):
            phase = ground_params[k, 1] * x + ground_params[k, 2] * y + ground_params[k, 3]
            g += ground_params[k, 0] * math.sin(phase)
            c = ground_params[k, 0] * math.cos(phase)
            gx += c * ground_params[k, 1]
            gy += c * ground_params[k, 2]
        f = oz + t * dz - g
        df = dz - gx * dx - gy * dy
        if df >= 0.0:
            return math.inf
        step = f / df
        t -= step
        if abs(step) < 1e-5:
            break
    if t <= 0.0 or t > max_distance:
        return math.inf
    return t


def ray_ground_distance_numpy(
    ground_params: NDArray[np.float64],
    origins: NDArray[np.float64],
    dirs: NDArray[np.float64],
    max_distance: float,
) -> NDArray[np.float64]:
    """Plain-numpy twin of :func:`ray_ground_distance` for (N, 3) origins and unit dirs."""
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    f0 = o[:, 2] - ground_height_m(ground_params, o[:, 0], o[:, 1])
    valid = (f0 > 0.0) & (d[:, 2] < 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(valid, f0 / -np.where(valid, d[:, 2], -1.0), np.inf)
    valid &= t <= 4.0 * max_distance
    t = np.where(valid, t, 1.0)
    for _ in range(12):
        x = o[:, 0] + t * d[:, 0]
        y = o[:, 1] + t * d[:, 1]
        g = ground_height_m(ground_params, x, y)
        gx, gy = ground_gradient(ground_params, x, y)
        f = o[:, 2] + t * d[:, 2] - g
        df = d[:, 2] - gx * d[:, 0] - gy * d[:, 1]
        valid &= df < 0.0
        t = np.where(valid, t - f / np.where(valid, df, -1.0), t)
    valid &= (t > 0.0) & (t <= max_distance)
    return np.where(valid, t, np.inf)


def world_from_ego_on_ground(
    ground_params: NDArray[np.float64], flat_pose: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(N, 4, 4) float64 world_from_ego of an ego standing on the ground.

    Args:
        ground_params: see the module docstring.
        flat_pose: (N, 3) float64 (x_m, y_m, yaw_rad) world.

    The ego frame's origin is on the ground under the rear axle (nuScenes' ego frame), its z
    axis the ground normal there and its x axis the heading ``yaw`` tilted into the ground.
    """
    p = np.asarray(flat_pose, dtype=np.float64).reshape(-1, 3)
    gx, gy = ground_gradient(ground_params, p[:, 0], p[:, 1])
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    up = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    up /= np.linalg.norm(up, axis=-1, keepdims=True)
    fwd = np.stack([c, s, gx * c + gy * s], axis=-1)
    left = np.cross(up, fwd)
    left /= np.linalg.norm(left, axis=-1, keepdims=True)
    fwd = np.cross(left, up)
    out = np.zeros((len(p), 4, 4), dtype=np.float64)
    out[:, :3, 0] = fwd
    out[:, :3, 1] = left
    out[:, :3, 2] = up
    out[:, 0, 3] = p[:, 0]
    out[:, 1, 3] = p[:, 1]
    out[:, 2, 3] = ground_height_m(ground_params, p[:, 0], p[:, 1])
    out[:, 3, 3] = 1.0
    return out
