"""The HDL-32E LIDAR_TOP sweep model on top of the ray-casting kernels of ``raycast``.

A sweep is one clockwise revolution of 50 ms ending at the sweep timestamp. Every azimuth
step fires its 32 beams at its own time from the pose the sensor has then, against the ground
and boxes that move meanwhile (rolling-shutter-like); the returns are then expressed in the
sensor frame at the sweep timestamp, which is how nuScenes compensates ego motion.

Boxes and hit ids as in :mod:`dogm_pipeline.synthetic.raycast`, at the sweep timestamp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.synthetic import rig
from dogm_pipeline.synthetic.raycast import CULL_MARGIN_M, HIT_NONE, cast_sweep_kernel


@dataclass(frozen=True, kw_only=True)
class SweepReturns:
    """The returns of one sweep.

    Attributes:
        points_lidar: (P, 5) float32 (x, y, z, intensity, ring) in the LiDAR frame at the
            sweep timestamp (the .pcd.bin layout).
        points_world: (P, 3) float64 the same points in the world frame.
        hit: (P,) int32 hit id of each point.
        expected_rays: (K,) int64 rays that would meet each box without other boxes.
        visible_rays: (K,) int64 rays whose first hit is each box (before dropout).
    """

    points_lidar: NDArray[np.float32]
    points_world: NDArray[np.float64]
    hit: NDArray[np.int32]
    expected_rays: NDArray[np.int64]
    visible_rays: NDArray[np.int64]


def beam_directions_lidar() -> NDArray[np.float64]:
    """(AZIMUTH_STEPS, NUM_BEAMS, 3) float64 unit beam directions in the LiDAR frame."""
    az = rig.firing_azimuth_rad()[:, None]
    el = rig.BEAM_ELEVATION_RAD[None, :]
    shape = (rig.AZIMUTH_STEPS, rig.NUM_BEAMS)
    return np.stack(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.broadcast_to(np.sin(el), shape)],
        axis=-1,
    )


_BEAM_DIRECTIONS_LIDAR = beam_directions_lidar()
GROUND_REFLECTIVITY = 12.0


@numba.njit(cache=True)
def assemble_points_kernel(
    origins: np.ndarray,
    dirs: np.ndarray,
    range_m: np.ndarray,
    hit_id: np.ndarray,
    cos_in: np.ndarray,
    range_noise_m: np.ndarray,
    keep_u: np.ndarray,
    intensity_noise: np.ndarray,
    dropout: float,
    box_intensity: np.ndarray,
    lidar_from_world_ref: np.ndarray,
    out_points_lidar: np.ndarray,
    out_points_world: np.ndarray,
    out_hit: np.ndarray,
) -> int:
    """Turn cast rays into returns: noise, dropout, range gate, intensity, frame change.

    Args:
        origins, dirs: (A, 3), (A, B, 3) float64 world rays of :func:`cast_sweep_kernel`.
        range_m, hit_id, cos_in: (A, B) its outputs.
        range_noise_m: (A, B) float64 range noise added to each ray, metres.
        keep_u: (A, B) float64 uniforms; a return is dropped where keep_u < dropout.
        intensity_noise: (A, B) float64 factors of the intensity.
        dropout: drop probability.
        box_intensity: (K,) float64 reflectivity of each box (0..255).
        lidar_from_world_ref: (4, 4) float64 sensor frame at the sweep timestamp.
        out_points_lidar: (A * B, 5) float32 (x, y, z, intensity, ring), filled in order of
            azimuth step then beam.
        out_points_world: (A * B, 3) float64 world points. out_hit: (A * B,) int32 hit ids.

    Returns:
        Number of returns written.
    """
    m = lidar_from_world_ref
    n = 0
    for a in range(range_m.shape[0]):
        for b in range(range_m.shape[1]):
            h = hit_id[a, b]
            if h == HIT_NONE or keep_u[a, b] < dropout:
                continue
            r = range_m[a, b] + range_noise_m[a, b]
            if r < rig.LIDAR_MIN_RANGE_M or r > rig.LIDAR_MAX_RANGE_M:
                continue
            x = origins[a, 0] + r * dirs[a, b, 0]
            y = origins[a, 1] + r * dirs[a, b, 1]
            z = origins[a, 2] + r * dirs[a, b, 2]
            reflect = box_intensity[h] if h >= 0 else GROUND_REFLECTIVITY
            inten = reflect * (0.35 + 0.65 * cos_in[a, b]) * intensity_noise[a, b]
            out_points_world[n, 0] = x
            out_points_world[n, 1] = y
            out_points_world[n, 2] = z
            out_points_lidar[n, 0] = m[0, 0] * x + m[0, 1] * y + m[0, 2] * z + m[0, 3]
            out_points_lidar[n, 1] = m[1, 0] * x + m[1, 1] * y + m[1, 2] * z + m[1, 3]
            out_points_lidar[n, 2] = m[2, 0] * x + m[2, 1] * y + m[2, 2] * z + m[2, 3]
            out_points_lidar[n, 3] = round(min(max(inten, 0.0), 255.0))
            out_points_lidar[n, 4] = b
            out_hit[n] = h
            n += 1
    return n


def assemble_points_numpy(
    origins: NDArray[np.float64],
    dirs: NDArray[np.float64],
    range_m: NDArray[np.float64],
    hit_id: NDArray[np.int32],
    cos_in: NDArray[np.float64],
    range_noise_m: NDArray[np.float64],
    keep_u: NDArray[np.float64],
    intensity_noise: NDArray[np.float64],
    dropout: float,
    box_intensity: NDArray[np.float64],
    lidar_from_world_ref: NDArray[np.float64],
) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.int32]]:
    """Plain-numpy twin of :func:`assemble_points_kernel`; returns the three output arrays."""
    r_all = range_m + range_noise_m
    keep = (
        (hit_id != HIT_NONE)
        & (keep_u >= dropout)
        & (r_all >= rig.LIDAR_MIN_RANGE_M)
        & (r_all <= rig.LIDAR_MAX_RANGE_M)
    )
    a_idx, b_idx = np.nonzero(keep)
    r = r_all[a_idx, b_idx]
    pts_world = origins[a_idx] + r[:, None] * dirs[a_idx, b_idx]
    hit = hit_id[a_idx, b_idx].astype(np.int32)
    reflect = np.where(hit >= 0, box_intensity[np.maximum(hit, 0)], GROUND_REFLECTIVITY)
    inten = reflect * (0.35 + 0.65 * cos_in[a_idx, b_idx]) * intensity_noise[a_idx, b_idx]
    pts = pts_world @ lidar_from_world_ref[:3, :3].T + lidar_from_world_ref[:3, 3]
    out = np.empty((len(r), 5), dtype=np.float32)
    out[:, :3] = pts
    out[:, 3] = np.round(np.clip(inten, 0.0, 255.0))
    out[:, 4] = b_idx
    return out, pts_world, hit


@numba.njit(cache=True)
def dropout_runs_kernel(u: np.ndarray, p: float, run: float, out: np.ndarray) -> None:
    """Dropouts in runs along each beam's azimuth steps: ``out`` (A, B) bool, True where a
    return is lost, from uniforms ``u`` (A, B): a two-state chain per beam whose lost state
    holds a fraction ``p`` of the steps in runs of ``run`` steps on average (run > 1).
    The first step is lost with probability p; a lost step stays lost with probability
    1 - 1 / run, a kept one starts a run with p / (run (1 - p))."""
    stay = 1.0 - 1.0 / run
    start = p / (run * (1.0 - p))
    for b in range(u.shape[1]):
        lost = u[0, b] < p
        out[0, b] = lost
        for a in range(1, u.shape[0]):
            lost = u[a, b] < (stay if lost else start)
            out[a, b] = lost


def dropout_runs_numpy(u: NDArray[np.float64], p: float, run: float) -> NDArray[np.bool_]:
    """Plain-numpy twin of :func:`dropout_runs_kernel`; returns ``out``."""
    out = np.empty(u.shape, dtype=bool)
    stay, start = 1.0 - 1.0 / run, p / (run * (1.0 - p))
    out[0] = u[0] < p
    for a in range(1, u.shape[0]):
        out[a] = u[a] < np.where(out[a - 1], stay, start)
    return out


def cast_sweep(
    *,
    world_from_lidar_steps: NDArray[np.float64],
    lidar_from_world_ref: NDArray[np.float64],
    step_dt_s: NDArray[np.float64],
    boxes: NDArray[np.float64],
    box_intensity: NDArray[np.float64],
    ground_params: NDArray[np.float64],
    rng: np.random.Generator,
    range_noise_m: float,
    dropout: float,
    box_porosity_per_m: NDArray[np.float64] | None = None,
    dropout_run_beams: float = 1.0,
    reflection_fraction: float = 0.0,
    reflection_max_m: float = 12.0,
    reflection_max_cos: float = 1.0,
) -> SweepReturns:
    """One motion-compensated sweep.

    Args:
        world_from_lidar_steps: (A, 4, 4) float64 sensor pose at each azimuth step's firing.
        lidar_from_world_ref: (4, 4) float64 inverse sensor pose at the sweep timestamp.
        step_dt_s: (A,) float64 firing time minus the sweep timestamp, seconds (<= 0).
        boxes: (K, 10) float64 boxes at the sweep timestamp (module docstring).
        box_intensity: (K,) float64 reflectivity of each box, 0..255 at normal incidence.
        ground_params: (G, 4) float64.
        rng: seeded generator of the noise of this sweep.
        range_noise_m: standard deviation of the Gaussian range noise.
        dropout: probability that a return is lost.
        box_porosity_per_m: (K,) float64 extinction of porous boxes (vegetation), 1/m; None
            or 0: solid (see :func:`dogm_pipeline.synthetic.raycast.cast_sweep_kernel`).
        dropout_run_beams: mean length of a run of lost returns along a beam's azimuth
            steps; 1: each return is lost on its own (:func:`dropout_runs_kernel`).
        reflection_fraction: fraction of returns that come back by a detour (multipath off
            wet road, glass, car bodies): their range grows by U(1, reflection_max_m) m, so
            a ground return lands below the ground.
        reflection_max_cos: only returns whose incidence cosine is below this come back
            by a detour (a specular detour needs a grazing ray; 1: any return).

    The random draws keep their order (range noise, dropout, intensity, then the porous
    depths and the reflections only where those are on), so a sweep without the last
    three is the same as before they existed.
    """
    num_boxes = len(boxes)
    _check_shape("world_from_lidar_steps", world_from_lidar_steps, (rig.AZIMUTH_STEPS, 4, 4))
    _check_shape("lidar_from_world_ref", lidar_from_world_ref, (4, 4))
    _check_shape("step_dt_s", step_dt_s, (rig.AZIMUTH_STEPS,))
    _check_shape("boxes", boxes, (num_boxes, 10))
    _check_shape("box_intensity", box_intensity, (num_boxes,))
    dirs_lidar = _BEAM_DIRECTIONS_LIDAR
    rot = world_from_lidar_steps[:, :3, :3]
    origins = np.ascontiguousarray(world_from_lidar_steps[:, :3, 3])
    dirs = np.ascontiguousarray(np.einsum("aij,abj->abi", rot, dirs_lidar))
    num_steps, num_beams = dirs.shape[:2]
    boxes = np.ascontiguousarray(boxes, dtype=np.float64).reshape(-1, 10)
    travel = np.hypot(boxes[:, 7], boxes[:, 8]) * float(np.max(np.abs(step_dt_s)))
    radius = 0.5 * np.hypot(boxes[:, 4], boxes[:, 5]) + travel + CULL_MARGIN_M
    out_range = np.empty((num_steps, num_beams))
    out_hit = np.empty((num_steps, num_beams), dtype=np.int32)
    out_cos = np.empty((num_steps, num_beams))
    expected = np.zeros(len(boxes), dtype=np.int64)
    cull_beam = int(np.argmin(np.abs(rig.BEAM_ELEVATION_RAD)))
    shape = (num_steps, num_beams)
    noise = rng.standard_normal(shape) * range_noise_m
    keep_u = rng.uniform(size=shape)
    intensity_noise = rng.uniform(0.8, 1.2, size=shape)
    porosity = np.zeros(len(boxes))
    if box_porosity_per_m is not None:
        _check_shape("box_porosity_per_m", box_porosity_per_m, (num_boxes,))
        porosity = np.ascontiguousarray(box_porosity_per_m, dtype=np.float64)
    porous_u = np.zeros((0, 0))
    if (porosity > 0).any():
        porous_u = 1.0 - rng.uniform(size=shape)  # in (0, 1]
    detour_m = np.zeros(0)
    if reflection_fraction > 0.0:
        detour = rng.uniform(size=shape) < reflection_fraction
        detour_m = np.where(detour, rng.uniform(1.0, reflection_max_m, size=shape), 0.0)
    if dropout_run_beams > 1.0 and dropout > 0.0:
        lost = np.empty(shape, dtype=bool)
        dropout_runs_kernel(keep_u, float(dropout), float(dropout_run_beams), lost)
        keep_u = np.where(lost, -1.0, 2.0)  # assemble_points drops keep_u < dropout
    cast_sweep_kernel(
        origins,
        dirs,
        np.ascontiguousarray(step_dt_s, dtype=np.float64),
        boxes,
        radius,
        np.ascontiguousarray(ground_params, dtype=np.float64),
        rig.LIDAR_MAX_RANGE_M,
        cull_beam,
        out_range,
        out_hit,
        out_cos,
        expected,
        porosity,
        porous_u,
    )
    if detour_m.size:  # after the cast: the incidence of each return is known
        if reflection_max_cos < 1.0:
            detour_m = np.where(out_cos < reflection_max_cos, detour_m, 0.0)
        noise = noise + detour_m
    visible = np.bincount(out_hit[out_hit >= 0].ravel(), minlength=len(boxes)).astype(np.int64)
    points_lidar = np.empty((num_steps * num_beams, 5), dtype=np.float32)
    points_world = np.empty((num_steps * num_beams, 3), dtype=np.float64)
    hit = np.empty(num_steps * num_beams, dtype=np.int32)
    count = assemble_points_kernel(
        origins,
        dirs,
        out_range,
        out_hit,
        out_cos,
        noise,
        keep_u,
        intensity_noise,
        float(dropout),
        np.ascontiguousarray(box_intensity, dtype=np.float64),
        np.ascontiguousarray(lidar_from_world_ref, dtype=np.float64),
        points_lidar,
        points_world,
        hit,
    )
    return SweepReturns(
        points_lidar=points_lidar[:count].copy(),
        points_world=points_world[:count].copy(),
        hit=hit[:count].copy(),
        expected_rays=expected,
        visible_rays=visible,
    )


def _check_shape(name: str, array: NDArray, shape: tuple[int, ...]) -> None:
    if np.shape(array) != shape:
        raise ValueError(f"{name} must have shape {shape}, got {np.shape(array)}")
