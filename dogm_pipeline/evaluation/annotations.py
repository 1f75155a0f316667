"""Scoring the filter against a real scene's keyframe annotations (nuScenes boxes)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np
from numpy.typing import NDArray

from data_schemas import v1
from dogm_pipeline.categories import VEHICLE_CATEGORIES
from dogm_pipeline.evaluation.counts import EvalCounts
from dogm_pipeline.evaluation.frame import (
    FIRST_SECOND_US,
    FrameContext,
    TruthObject,
    score_frame,
    speed_rate_mps2,
    vehicle_kind,
)
from dogm_pipeline.evaluation.pictures import KeyframePictures
from dogm_pipeline.filter.errors import FilterError
from dogm_pipeline.filter.frames import DogmFrame
from dogm_pipeline.sensors.records import SceneRecord

#: the real static world: occupied cells outside every annotation box grown by this much
STATIC_OUTSIDE_M = 1.0


def score_annotations(
    frames: Iterable[DogmFrame],
    scene: SceneRecord,
    counts: EvalCounts,
    margin_m: float = 0.3,
    *,
    measured: Mapping[int, NDArray[np.bool_]] | None = None,
    pictures: KeyframePictures | None = None,
) -> None:
    """Add one real scene's frames (any iterable, read once) to ``counts`` (keyframe
    annotations). ``measured``: timestamp -> (H, W) bool occupied measurement cells of the
    keyframes (for the breakdown; read when its frame is scored); ``pictures`` is offered
    every frame."""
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
    previous: DogmFrame | None = None
    for fr in frames:
        kf = by_token.get(fr.sample_token)
        if kf is None:
            raise FilterError(f"scene {scene.name}: no keyframe for sample {fr.sample_token}")
        objs = []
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
            v = np.asarray(b.velocity_world_mps, dtype=np.float64)[:2]
            in_view_us = fr.timestamp_us - first_us.get(b.instance_token, fr.timestamp_us)
            old = in_view_us >= FIRST_SECOND_US
            is_vehicle = b.category_name in VEHICLE_CATEGORIES
            kind = "other"
            if is_vehicle and old:
                parked = "vehicle.parked" in b.attribute_names
                moving = np.isfinite(v).all() and math.hypot(*v) >= v1.DYNAMIC_SPEED_MPS
                kind = vehicle_kind(parked, bool(moving), b.num_lidar_pts)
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
                    in_view_s=in_view_us * 1e-6,
                )
            )
        context = FrameContext(
            previous=previous,
            measured=None if measured is None else measured.get(fr.timestamp_us),
            scene=scene.name,
        )
        # static world: occupied cells outside every annotation box grown by 1 m
        score_frame(
            fr, objs, None, counts, margin_m, truth_free=False,
            static_outside_m=STATIC_OUTSIDE_M, context=context, pictures=pictures,
        )  # fmt: skip
        previous = fr
