"""What a dataroot's LiDAR sweeps look like to the filter (``dogm lidar-stats``).

The figures that tell a real scan from a synthetic one, measured the same way on both; the
defaults of the synthetic LiDAR's realism options (:class:`dogm_pipeline.synthetic.SynthConfig`)
come from them (docs/synthetic.md). Per keyframe sweep, pooled over the scene's keyframes:

    beams_missing_fraction: beams of the ground-facing rings (elevation -20 .. -9 degrees,
        which meet the ground 5-12 m out, past the ego's body) without a return: the azimuth
        gaps of each ring's returns, in firing steps of 360 / AZIMUTH_STEPS degrees;
    missing_run_beams: the mean length of those gaps, in beams (1: isolated dropouts);
    below_ground_fraction: returns more than ``BELOW_GROUND_M`` below the sensor model's
        ground (reflections: wet road, glass, car bodies);
    below_ground_range_m_q10 / _q50 / _q90, below_ground_depth_m_q10 / _q50 / _q90: the
        horizontal range from the sensor of those returns and their depth below the
        ground, 10th, 50th and 90th percentiles;
    ground_spread_m: robust spread (1.4826 x the median absolute deviation) of the height
        of ground returns 4-15 m out about the median of their 1 m cell: range noise and
        roughness;
    obstacle_depth_jump_fraction: obstacle returns whose next return in the same ring is an
        obstacle more than ``DEPTH_JUMP_M`` nearer or farther (porous vegetation, clutter,
        thin objects);
    measured_consistency: occupied measurement cells (z_occ >= 0.5) within 30 m with an
        occupied cell within one cell at the previous keyframe (same world place): how much
        of a scan the next one half a second later repeats;
    occupied_area_m2: occupied measurement area within 30 m per keyframe.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from dogm_pipeline.filter import sensor_kernels as S
from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.particle_filter import GridAnchor, shift_grid
from dogm_pipeline.filter.sensor_kernels_reference import ground_at_reference
from dogm_pipeline.filter.sensor_model import InverseSensorModel
from dogm_pipeline.sensors.records import LidarSweep, SceneRecord
from dogm_pipeline.synthetic.rig import AZIMUTH_STEPS

#: rings whose beams point this far down meet the ground 5-12 m out (degrees)
GROUND_RING_ELEVATION_DEG = (-20.5, -8.5)
BELOW_GROUND_M = 0.5
DEPTH_JUMP_M = 0.5
#: ground returns: below this height above the sensor model's ground, 4-15 m out
GROUND_HEIGHT_M = 0.15
GROUND_RANGE_M = (4.0, 15.0)
CONSISTENCY_RANGE_M = 30.0


def sweep_stats(
    points: NDArray[np.float32], sweep: LidarSweep, model: InverseSensorModel
) -> dict[str, Any]:
    """Raw counts of one sweep (see :func:`scene_stats`); ``points`` (N, 5) float32 x, y, z,
    intensity, ring in the LiDAR frame, nuScenes' layout (returns nearer than 1 m count as
    no return, as the real files encode them)."""
    sc = model.config.sensor
    xyz = np.ascontiguousarray(points[:, :3], np.float32)
    ring = points[:, 4].astype(np.int64)
    r3 = np.linalg.norm(xyz.astype(np.float64), axis=1)
    ret = r3 >= 1.0
    # elevation of each ring: the median of its returns
    elev = np.full(32, np.nan)
    for k in range(32):
        sel = ret & (ring == k)
        if sel.any():
            elev[k] = np.degrees(np.median(np.arcsin(xyz[sel, 2] / r3[sel])))
    lo, hi = GROUND_RING_ELEVATION_DEG
    ground_rings = np.flatnonzero((elev >= lo) & (elev <= hi))
    step = 2 * math.pi / AZIMUTH_STEPS
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    missing = 0
    runs: list[int] = []
    for k in ground_rings:
        a = np.sort(az[ret & (ring == k)])
        if a.size < 2:
            continue
        gaps = np.diff(np.concatenate([a, [a[0] + 2 * math.pi]]))
        lost = np.maximum(np.rint(gaps / step).astype(np.int64) - 1, 0)
        missing += int(lost.sum())
        runs.extend(lost[lost > 0].tolist())
    beams = int(len(ground_rings) * AZIMUTH_STEPS)
    # the sensor model's view: points in its frame, its ground, heights
    world_from_lidar = sweep.world_from_ego @ sweep.ego_from_lidar
    rel_from_lidar = world_from_lidar[:3, :].copy()
    rel_from_lidar[0, 3] -= sweep.world_from_ego[0, 3]
    rel_from_lidar[1, 3] -= sweep.world_from_ego[1, 3]
    rel_from_lidar[2, 3] -= sweep.world_from_ego[2, 3]
    rel = np.empty((len(xyz), 3))
    keep = np.empty(len(xyz), np.bool_)
    S.points_kernel(
        xyz, np.ascontiguousarray(sweep.ego_from_lidar[:3, :]), rel_from_lidar, model.ego_box,
        sc.min_range_m, rel, keep,
    )  # fmt: skip
    S.ground_kernel(
        rel, keep, model.ground_cells, sc.ground_cell_m, sc.ground_percentile,
        sc.ground_min_points, sc.ground_max_step_m, True, model.ground,
    )  # fmt: skip
    h = rel[:, 2] - ground_at_reference(model.ground, sc.ground_cell_m, rel[:, 0], rel[:, 1])
    rh = np.hypot(rel[:, 0], rel[:, 1])
    below_sel = keep & (h < -BELOW_GROUND_M)
    below = int(below_sel.sum())
    # ground spread about the median of each 1 m cell
    gsel = (
        keep & (np.abs(h) < GROUND_HEIGHT_M) & (rh >= GROUND_RANGE_M[0]) & (rh < GROUND_RANGE_M[1])
    )
    spread = float("nan")
    if gsel.sum() > 50:
        cell = np.floor(rel[gsel, 0]).astype(np.int64) * 100_003 + np.floor(rel[gsel, 1]).astype(
            np.int64
        )
        _, inv = np.unique(cell, return_inverse=True)
        z = rel[gsel, 2]
        med = np.array([np.median(z[inv == i]) for i in range(inv.max() + 1)])
        dev = np.abs(z - med[inv])
        spread = float(1.4826 * np.median(dev))
    # depth jumps between neighbouring obstacle returns of a ring
    obstacle = keep & (h >= sc.obstacle_min_height_m) & (h <= sc.obstacle_max_height_m)
    jumps = 0
    pairs = 0
    for k in range(32):
        idx = np.flatnonzero(obstacle & (ring == k))
        if idx.size < 2:
            continue
        order = idx[np.argsort(az[idx])]
        da = np.diff(az[order])
        near = da < 1.5 * step  # neighbouring firings
        dr = np.abs(np.diff(rh[order]))
        pairs += int(near.sum())
        jumps += int((near & (dr > DEPTH_JUMP_M)).sum())
    return {
        "beams": beams,
        "missing": missing,
        "runs": runs,
        "returns": int(keep.sum()),
        "below": below,
        "below_range": rh[below_sel],
        "below_depth": -h[below_sel],
        "spread": spread,
        "pairs": pairs,
        "jumps": jumps,
    }


def _quantiles(name: str, arrays: list[NDArray[np.float64]]) -> dict[str, float]:
    """``{name}_q10``, ``_q50``, ``_q90`` of the pooled values (NaN when there are none)."""
    values = np.concatenate(arrays) if arrays else np.zeros(0)
    q = np.percentile(values, (10, 50, 90)) if values.size else np.full(3, math.nan)
    return {f"{name}_q{p}": float(v) for p, v in zip((10, 50, 90), q, strict=True)}


def scene_stats(
    scene: SceneRecord,
    config: FilterConfig,
    load_points: Callable[[LidarSweep], NDArray[np.float32]],
) -> dict[str, Any]:
    """The module's figures over the keyframes of one scene (the keyframe sweeps only, so a
    scene with sweeps and one without give the same figures)."""
    model = InverseSensorModel(config)
    res = config.resolution_m
    anchor: GridAnchor | None = None
    prev: tuple[NDArray[np.bool_], int, int] | None = None
    parts: list[dict[str, Any]] = []
    consistent = 0
    compared = 0
    area = []
    near_mask = None
    for kf in scene.keyframes:
        sweep = kf.lidar
        points = load_points(sweep)
        parts.append(sweep_stats(points, sweep, model))
        ex, ey = float(sweep.world_from_ego[0, 3]), float(sweep.world_from_ego[1, 3])
        if anchor is None:
            anchor = GridAnchor(origin_x_m=ex, origin_y_m=ey, resolution_m=res)
        kx, ky = anchor.cells_for(ex, ey)
        z_occ, _ = model.measure(
            points, sweep.world_from_ego, sweep.ego_from_lidar, anchor.center(kx, ky)
        )
        occ = z_occ >= 0.5
        if near_mask is None:
            xy = config.grid.cell_centers_local()
            near_mask = np.hypot(xy[..., 0], xy[..., 1]) < CONSISTENCY_RANGE_M
        occ &= near_mask
        area.append(float(occ.sum()) * res * res)
        if prev is not None:
            ref = ndimage.binary_dilation(shift_grid(prev[0], kx - prev[1], ky - prev[2]))
            consistent += int((occ & ref).sum())
            compared += int(occ.sum())
        prev = (occ, kx, ky)
    beams = sum(p["beams"] for p in parts)
    runs = [r for p in parts for r in p["runs"]]
    spreads = [p["spread"] for p in parts if math.isfinite(p["spread"])]
    returns = sum(p["returns"] for p in parts)
    pairs = sum(p["pairs"] for p in parts)
    return {
        "keyframes": len(parts),
        "beams_missing_fraction": sum(p["missing"] for p in parts) / beams if beams else math.nan,
        "missing_run_beams": float(np.mean(runs)) if runs else math.nan,
        "below_ground_fraction": sum(p["below"] for p in parts) / returns if returns else math.nan,
        **_quantiles("below_ground_range_m", [p["below_range"] for p in parts]),
        **_quantiles("below_ground_depth_m", [p["below_depth"] for p in parts]),
        "ground_spread_m": float(np.median(spreads)) if spreads else math.nan,
        "obstacle_depth_jump_fraction": sum(p["jumps"] for p in parts) / pairs
        if pairs
        else math.nan,
        "measured_consistency": consistent / compared if compared else math.nan,
        "occupied_area_m2": float(np.mean(area)) if area else math.nan,
        "returns_per_sweep": returns / len(parts) if parts else math.nan,
    }


def dataset_lidar_stats(
    dataroot: Any, version: str, config: FilterConfig, scenes: list[str] | None = None
) -> dict[str, Any]:
    """:func:`scene_stats` of every scene (or of ``scenes``) of a dataroot, by scene name."""
    from dogm_pipeline.sensors.nuscenes_reader import NuScenesReader
    from dogm_pipeline.sensors.points import load_lidar_points

    reader = NuScenesReader(dataroot, version)
    names = scenes or reader.scene_names()
    return {
        name: scene_stats(reader.scene(name, lidar_rate="keyframes"), config, load_lidar_points)
        for name in names
    }
