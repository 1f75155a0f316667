"""Scoring the filter against a synthetic world's truth file (``synthetic_truth/<scene>.npz``
of :mod:`dogm_pipeline.synthetic.writer`)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from data_schemas import v1
from dogm_pipeline.categories import VEHICLE_CATEGORIES
from dogm_pipeline.evaluation.counts import EvalCounts
from dogm_pipeline.evaluation.frame import (
    FIRST_SECOND_US,
    MIN_LIDAR_POINTS,
    FrameContext,
    TruthObject,
    grown_boxes,
    score_frame,
    speed_rate_mps2,
    vehicle_kind,
)
from dogm_pipeline.evaluation.pictures import KeyframePictures
from dogm_pipeline.filter.errors import FilterError
from dogm_pipeline.filter.frames import DogmFrame
from dogm_pipeline.filter.perfect_sensor import box_mask


def score_synthetic(
    frames: Iterable[DogmFrame],
    truth_path: Path,
    counts: EvalCounts,
    margin_m: float = 0.3,
    *,
    measured: Mapping[int, NDArray[np.bool_]] | None = None,
    pictures: KeyframePictures | None = None,
    lidar_points: Mapping[int, Mapping[str, int]] | None = None,
) -> None:
    """Add one synthetic scene's frames (in time order; any iterable, read once) to
    ``counts`` (truth file of synthetic/writer). ``measured`` and ``pictures`` as in
    :func:`.annotations.score_annotations`. ``lidar_points``: per keyframe timestamp, the
    returns of its sweep on each instance token (the annotations' ``num_lidar_pts``; an
    object not listed has none): vehicles are scored from MIN_LIDAR_POINTS on, as on real
    scenes; None: every vehicle counts as hit."""
    if not truth_path.exists():
        raise FilterError(f"synthetic truth file {truth_path} is missing")
    t = np.load(truth_path)
    stamps = t["sweep_timestamps_us"]
    cats = t["object_category"]
    size = t["object_size_wlh_m"]
    pose = t["object_pose"]
    vel = t["object_velocity_mps"]
    present = t["object_present"]
    parked = t["object_parked"]
    tokens = t["object_instance_token"]
    sb = t["static_boxes"]
    static_boxes = (
        np.column_stack([sb[:, 0], sb[:, 1], sb[:, 2], sb[:, 3], sb[:, 4]]) if len(sb) else None
    )
    # "in view": the first keyframe where the object's (grown) footprint holds an occupied
    # cell of the filter output (the truth file has no per-object LiDAR point counts). One
    # pass in time order: a frame only needs the first sightings up to its own time, so the
    # frames can come from a generator and are not kept
    never = np.iinfo(np.int64).max
    first_us = np.full(cats.shape[0], never, dtype=np.int64)
    times_s = (stamps - stamps[0]) * 1e-6
    speeds = np.hypot(vel[..., 0], vel[..., 1])
    last_us: int | None = None
    previous: DogmFrame | None = None
    for fr in frames:
        if last_us is not None and fr.timestamp_us <= last_us:
            raise FilterError(
                f"{truth_path}: frames must come in strictly increasing time order, got "
                f"{fr.timestamp_us} us after {last_us} us"
            )
        last_us = fr.timestamp_us
        idx = np.flatnonzero(stamps == fr.timestamp_us)
        if idx.size == 0:
            raise FilterError(f"{truth_path}: no truth for timestamp {fr.timestamp_us} us")
        ti = int(idx[0])
        occ = (fr.states[1] + fr.states[2]) >= 0.5
        center = (fr.grid_pose.x_m, fr.grid_pose.y_m)
        hits = None if lidar_points is None else lidar_points.get(fr.timestamp_us, {})
        for j in np.flatnonzero(present[ti] & (first_us == never)):
            box = np.array([pose[ti, j, 0], pose[ti, j, 1], pose[ti, j, 2], size[j, 1], size[j, 0]])
            if (box_mask(fr.grid, center, grown_boxes(box, margin_m)) & occ).any():
                first_us[j] = fr.timestamp_us
        objs = []
        for j in range(cats.shape[0]):
            if not present[ti, j]:
                continue
            box = np.array([pose[ti, j, 0], pose[ti, j, 1], pose[ti, j, 2], size[j, 1], size[j, 0]])
            is_vehicle = str(cats[j]) in VEHICLE_CATEGORIES
            speed = float(np.hypot(*vel[ti, j]))
            old = fr.timestamp_us - first_us[j] >= FIRST_SECOND_US
            kind = "other"
            if is_vehicle and old:
                pts = MIN_LIDAR_POINTS if hits is None else hits.get(str(tokens[j]), 0)
                kind = vehicle_kind(bool(parked[j]), speed >= v1.DYNAMIC_SPEED_MPS, pts)
            accel = float("nan")
            if kind == "moving":
                here = present[:, j]
                accel = speed_rate_mps2(times_s[here], speeds[here, j], float(times_s[ti]))
            objs.append(
                TruthObject(
                    box=box,
                    velocity=vel[ti, j].astype(np.float64),
                    kind=kind,
                    key=str(j),
                    accel_mps2=accel,
                    in_view_s=(fr.timestamp_us - first_us[j]) * 1e-6
                    if first_us[j] != never
                    else float("nan"),
                )
            )
        context = FrameContext(
            previous=previous,
            measured=None if measured is None else measured.get(fr.timestamp_us),
            scene=truth_path.stem,
        )
        score_frame(
            fr, objs, static_boxes, counts, margin_m, truth_free=True, context=context,
            pictures=pictures,
        )  # fmt: skip
        previous = fr
