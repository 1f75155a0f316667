"""DOGM output frames (CONVENTIONS.md §3) and the scene runner.

Four states per cell (float32, sum 1): P_F = m_F, P_U = 1 - m_O - m_F,
P_D = rho_p * pi_dyn (m_O in the regions the refutation found moving;
FilterConfig.persistent_dynamic) or m_O * pi_dyn, P_S = m_O - P_D. The velocity is the
cells' particle mean, fused per rigid region of dynamic cells when
FilterConfig.velocity_fusion is "rigid" (filter/fusion.py).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.filter import kernels as K
from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.errors import FilterError
from dogm_pipeline.filter.fusion import fuse_rigid_velocity
from dogm_pipeline.filter.particle_filter import ParticleFilter
from dogm_pipeline.filter.sensor_model import InverseSensorModel
from dogm_pipeline.geometry import FlatPose, GridSpec
from dogm_pipeline.sensors.records import LidarSweep, SceneRecord

#: state channel order of DogmFrame.states
STATE_NAMES = ("free", "static", "dynamic", "unknown")


@dataclass(frozen=True, kw_only=True)
class DogmFrame:
    """The filter's output at one keyframe, on its world-aligned grid (yaw 0)."""

    timestamp_us: int
    sample_token: str
    grid: GridSpec
    #: world pose of the grid centre; yaw is 0 (the grid is world-aligned)
    grid_pose: FlatPose
    #: (4, H, W) float32 free, static, dynamic, unknown; sums to 1
    states: NDArray[np.float32] = field(repr=False)
    #: (2, H, W) float32 world-referenced velocity in grid channels (along col, along row),
    #: m/s: the cell's particle mean, or its region's fused velocity (velocity_fusion)
    velocity: NDArray[np.float32] = field(repr=False)
    #: (3, H, W) float32 (var along col, var along row, cov), (m/s)^2, of the cell's particles
    velocity_cov: NDArray[np.float32] = field(repr=False)
    #: (H, W) bool: the cell had >= 2 persistent particles (with weight)
    velocity_valid: NDArray[np.bool_] = field(repr=False)


def frame_from_filter(pf: ParticleFilter, timestamp_us: int, sample_token: str) -> DogmFrame:
    """Build a DogmFrame from the filter's last cycle (computes the moments if needed)."""
    cfg = pf.config
    size = cfg.size_cells
    mom = pf.moments if pf.moments is not None else pf.compute_moments()
    states = np.empty((4, size, size), np.float32)
    velocity = np.empty((2, size, size), np.float32)
    velocity_cov = np.empty((3, size, size), np.float32)
    velocity_valid = np.empty((size, size), np.bool_)
    # the cells of the regions the refutation found moving in this cycle
    moving = np.zeros(0, np.uint8)
    if cfg.persistent_dynamic and pf.refuter is not None and pf.refuter.moved:
        moving = np.zeros(pf.ncells, np.uint8)
        moving[pf.refuter.cells] = 1
    K.output_kernel(
        pf.m_occ, pf.m_free, mom.pi_dyn, mom.mean_world_mps, mom.cov_world_mps2, mom.count,
        pf.rho_p, moving, cfg.persistent_dynamic, states.reshape(4, -1), velocity.reshape(2, -1), velocity_cov.reshape(3, -1),
        velocity_valid.reshape(-1),
    )  # fmt: skip
    if cfg.velocity_fusion == "rigid":
        velocity = fuse_rigid_velocity(
            states,
            velocity,
            velocity_cov,
            velocity_valid,
            cov_floor_mps2=cfg.fusion_cov_floor_mps2,
            bridge_cells=cfg.fusion_bridge_cells,
        )
    return DogmFrame(
        timestamp_us=int(timestamp_us),
        sample_token=sample_token,
        grid=cfg.grid,
        grid_pose=pf.grid_pose(),
        states=states,
        velocity=velocity,
        velocity_cov=velocity_cov,
        velocity_valid=velocity_valid,
    )


def _load_default(sweep: LidarSweep) -> NDArray[np.float32]:
    from dogm_pipeline.sensors.points import load_lidar_points

    return load_lidar_points(sweep)


def iter_scene(
    scene: SceneRecord,
    config: FilterConfig,
    *,
    load_points: Callable[[LidarSweep], NDArray[np.float32]] | None = None,
    on_sweep: Callable[[int, int], None] | None = None,
    on_measure: Callable[[LidarSweep, NDArray[np.float32], NDArray[np.float32]], None]
    | None = None,
) -> Iterator[DogmFrame]:
    """Filter every LiDAR record of the scene in time order, yielding one DogmFrame per
    keyframe as soon as it is made (a caller that scores or writes frames one by one
    holds one keyframe's grids, not the scene's).

    Args:
        scene: the reader's record; ``scene.lidar`` is filtered in order.
        config: the filter configuration.
        load_points: sweep -> (N, >=3) float32 sensor-frame points (default: the reader's
            ``load_lidar_points``, which raises SensorDataError on bad files).
        on_sweep: progress callback ``(i, n)`` after sweep ``i`` of ``n``.
        on_measure: called with ``(sweep, z_occ, z_free)`` ((H, W) float32 masses of the
            sweep's measurement) before the sweep's cycle, so before its frame is yielded.
    """
    load = load_points if load_points is not None else _load_default
    if not scene.lidar:
        raise FilterError(f"scene {scene.name} has no LiDAR records")
    stamps = [s.timestamp_us for s in scene.lidar]
    if any(b <= a for a, b in zip(stamps, stamps[1:], strict=False)):
        raise FilterError(f"scene {scene.name}: LiDAR timestamps are not strictly increasing")
    pf = ParticleFilter(config)
    ism = InverseSensorModel(config)
    n = len(scene.lidar)
    for i, sweep in enumerate(scene.lidar):
        pts = load(sweep)
        ego_x, ego_y = float(sweep.world_from_ego[0, 3]), float(sweep.world_from_ego[1, 3])
        pf.place_grid(ego_x, ego_y)
        pose = pf.grid_pose()
        z_occ, z_free = ism.measure(
            pts, sweep.world_from_ego, sweep.ego_from_lidar, (pose.x_m, pose.y_m)
        )
        if on_measure is not None:
            on_measure(sweep, z_occ, z_free)
        pf.step(z_occ, z_free, sweep.timestamp_us, compute_moments=sweep.is_key_frame)
        frame = (
            frame_from_filter(pf, sweep.timestamp_us, sweep.sample_token)
            if sweep.is_key_frame
            else None
        )
        if on_sweep is not None:
            on_sweep(i, n)
        if frame is not None:
            yield frame


def run_scene(
    scene: SceneRecord,
    config: FilterConfig,
    *,
    load_points: Callable[[LidarSweep], NDArray[np.float32]] | None = None,
    on_sweep: Callable[[int, int], None] | None = None,
) -> list[DogmFrame]:
    """All keyframes of :func:`iter_scene` in a list (same arguments)."""
    return list(iter_scene(scene, config, load_points=load_points, on_sweep=on_sweep))
