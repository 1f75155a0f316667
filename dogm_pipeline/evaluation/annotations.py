"""Scoring the filter against a real scene's keyframe annotations (nuScenes boxes)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from data_schemas import v1
from dogm_pipeline.categories import VEHICLE_CATEGORIES
from dogm_pipeline.evaluation.counts import EvalCounts
from dogm_pipeline.evaluation.frame import (
    FIRST_SECOND_US,
    TruthObject,
    grown_boxes,
    score_frame,
    speed_rate_mps2,
)
from dogm_pipeline.filter.errors import FilterError
from dogm_pipeline.filter.frames import DogmFrame
from dogm_pipeline.filter.perfect_sensor import box_mask
from dogm_pipeline.sensors.records import SceneRecord

#: a vehicle annotation is scored from this many LiDAR points on
MIN_LIDAR_POINTS = 20


def score_annotations(
    frames: Iterable[DogmFrame], scene: SceneRecord, counts: EvalCounts, margin_m: float = 0.3
) -> None:
    """Add one real scene's frames (any iterable, read once) to ``counts`` (keyframe
    annotations)."""
    by_token = {kf.sample_token: kf for kf in scene.keyframes}
    first_us: dict[str, int] = {}
    track: dict[str, list[tuple[float, float]]] = {}  # instance -> (t s, speed) where known
    t_first = scene.keyframes[0].timestamp_us if scene.keyframes else 0
    for key_frame in scene.keyframes:
        for b in key_frame.boxes:
            if b.num_lidar_pts >= 1 and b.instance_token not in first_us:
                first_us[b.instance_token] = key_frame.timestamp_us
            v2 = np.asarray(b.velocity_world_mps, dtype=np.float64)[:2]
            if np.isfinite(v2).all():
                track.setdefault(b.instance_token, []).append(
                    ((key_frame.timestamp_us - t_first) * 1e-6, math.hypot(*v2))
                )
    for fr in frames:
        kf = by_token.get(fr.sample_token)
        if kf is None:
            raise FilterError(f"scene {scene.name}: no keyframe for sample {fr.sample_token}")
        objs = []
        every = []
        for b in kf.boxes:
            box = np.array(
                [
                    b.center_world_m[0],
                    b.center_world_m[1],
                    b.yaw_world_rad,
                    b.size_wlh_m[1],
                    b.size_wlh_m[0],
                ]
            )
            every.append(box)
            v = np.asarray(b.velocity_world_mps, dtype=np.float64)[:2]
            old = (
                fr.timestamp_us - first_us.get(b.instance_token, fr.timestamp_us) >= FIRST_SECOND_US
            )
            is_vehicle = b.category_name in VEHICLE_CATEGORIES
            kind = "other"
            if is_vehicle and old and b.num_lidar_pts >= MIN_LIDAR_POINTS:
                if "vehicle.parked" in b.attribute_names:
                    kind = "parked"
                elif np.isfinite(v).all() and math.hypot(*v) >= v1.DYNAMIC_SPEED_MPS:
                    kind = "moving"
            accel = float("nan")
            if kind == "moving" and b.instance_token in track:
                tv = np.array(track[b.instance_token], dtype=np.float64)
                accel = speed_rate_mps2(tv[:, 0], tv[:, 1], (fr.timestamp_us - t_first) * 1e-6)
            objs.append(
                TruthObject(
                    box=box,
                    velocity=np.nan_to_num(v),
                    kind=kind,
                    key=b.instance_token,
                    accel_mps2=accel,
                )
            )
        score_frame(fr, objs, None, counts, margin_m, truth_free=False)
        # static world: occupied cells outside every (grown by 1 m) annotation box
        grid = fr.grid
        center = (fr.grid_pose.x_m, fr.grid_pose.y_m)
        st = fr.states
        occ = (st[1] + st[2]) >= 0.5
        boxes = grown_boxes(np.array(every).reshape(-1, 5), 1.0) if every else np.zeros((0, 5))
        outside = occ & ~box_mask(grid, center, boxes)
        counts.static_cells += int(outside.sum())
        counts.static_dynamic += int((outside & (st[2] > st[1])).sum())
