"""Scoring one DOGM frame against its truth objects, and the motion phase of a moving one.

Shared by both truth sources (:mod:`.synthetic_truth`, :mod:`.annotations`): they classify
each object as moving, parked or other and hand the frame here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.evaluation.breakdown import (
    NEAR_OBJECT_M,
    mover_previous_state,
    previous_state_masks,
)
from dogm_pipeline.evaluation.counts import EvalCounts
from dogm_pipeline.evaluation.pictures import KeyframePictures
from dogm_pipeline.filter.frames import DogmFrame
from dogm_pipeline.filter.perfect_sensor import box_mask
from dogm_pipeline.geometry import grid_channels_to_world_vectors

#: an object counts from its first second in view on
FIRST_SECOND_US = 1_000_000
#: a vehicle is scored at a keyframe from this many LiDAR returns of that keyframe's sweep
#: on it (nuScenes' ``num_lidar_pts``; the synthetic worlds count their own the same way)
MIN_LIDAR_POINTS = 20
#: the kind of a moving vehicle that its keyframe's sweep hits with fewer returns: counted
#: (``moving_vehicle_keyframes_few_lidar_points``), not scored
FEW_POINTS = "moving_few_points"
#: motion phases of the velocity error: |d speed / dt| below this is steady, m/s^2
ACCEL_THRESHOLD_MPS2 = 0.5
#: half-width of the central difference that gives d speed / dt, seconds
ACCEL_WINDOW_S = 0.5


def vehicle_kind(parked: bool, moving: bool, lidar_points: int) -> str:
    """The scoring kind of a vehicle that has been in view for FIRST_SECOND_US: "parked" or
    "moving" from MIN_LIDAR_POINTS returns of the keyframe's sweep on, else FEW_POINTS for
    a moving one and "other"; "other" also for a vehicle neither parked nor moving."""
    if lidar_points >= MIN_LIDAR_POINTS:
        return "parked" if parked else ("moving" if moving else "other")
    return FEW_POINTS if moving and not parked else "other"


def motion_phase(accel_mps2: float) -> str | None:
    """The phase of :data:`.counts.PHASES` of a truth acceleration (None: NaN, unknown)."""
    if not math.isfinite(accel_mps2):
        return None
    if accel_mps2 >= ACCEL_THRESHOLD_MPS2:
        return "accelerating"
    if accel_mps2 <= -ACCEL_THRESHOLD_MPS2:
        return "braking"
    return "steady"


def speed_rate_mps2(times_s: NDArray[np.float64], speeds: NDArray[np.float64], t_s: float) -> float:
    """Central difference of speed over +- ACCEL_WINDOW_S around t_s (clipped to the samples
    present; NaN with fewer than two distinct sample times)."""
    if times_s.size < 2:
        return float("nan")
    t0 = max(t_s - ACCEL_WINDOW_S, float(times_s[0]))
    t1 = min(t_s + ACCEL_WINDOW_S, float(times_s[-1]))
    if t1 - t0 <= 1e-6:
        return float("nan")
    v0, v1 = np.interp([t0, t1], times_s, speeds)
    return float((v1 - v0) / (t1 - t0))


def grown_boxes(boxes: NDArray[np.float64], margin_m: float) -> NDArray[np.float64]:
    """``boxes`` (N, 5) or (5,) x, y, yaw, length, width (world, m) as (N, 5) with length and
    width grown by ``2 * margin_m``."""
    b = np.array(boxes, dtype=np.float64).reshape(-1, 5)
    b[:, 3:5] += 2 * margin_m
    return b


@dataclass(frozen=True)
class TruthObject:
    """One truth object at one keyframe, classified for scoring."""

    box: NDArray[np.float64]  # (5,) x, y, yaw, length, width (world)
    velocity: NDArray[np.float64]  # (2,) world m/s
    kind: str  # "moving", "parked", "other", FEW_POINTS
    key: str
    #: d speed / dt of the truth, m/s^2 (NaN: unknown)
    accel_mps2: float = float("nan")
    #: time since the object came into view, seconds (NaN: unknown)
    in_view_s: float = float("nan")


@dataclass(frozen=True, kw_only=True)
class FrameContext:
    """What the breakdown of one frame needs beside the frame (all optional)."""

    #: the previous keyframe's frame of the same scene (None: the first keyframe)
    previous: DogmFrame | None = None
    #: (H, W) bool, occupied in this sweep's measurement (z_occ >= 0.5); None: unknown
    measured: NDArray[np.bool_] | None = None
    #: scene name, for the pictures
    scene: str = ""


def score_frame(
    frame: DogmFrame,
    objects: Sequence[TruthObject],
    static_boxes: NDArray[np.float64] | None,
    counts: EvalCounts,
    margin_m: float,
    *,
    truth_free: bool,
    static_outside_m: float | None = None,
    context: FrameContext | None = None,
    pictures: KeyframePictures | None = None,
) -> None:
    """Add one frame to ``counts``: the moving and parked ``objects`` whose centre lies in
    the grid, the static-world cells (the occupied cells of ``static_boxes`` (N, 5) world
    boxes; or, with ``static_outside_m``, the occupied cells outside every object's box
    grown by that much; neither: not scored), their breakdown (:mod:`.breakdown`, with
    ``context``), and, when ``truth_free`` (the truth lists every object), the occupied /
    free agreement. ``pictures`` is offered the frame."""
    ctx = context if context is not None else FrameContext()
    grid = frame.grid
    center = (frame.grid_pose.x_m, frame.grid_pose.y_m)
    st = frame.states
    occ = (st[1] + st[2]) >= 0.5
    dyn = st[2] > st[1]
    v_world = grid_channels_to_world_vectors(np.moveaxis(frame.velocity, 0, -1), 0.0)
    counts.keyframes += 1
    half = 0.5 * grid.length_m
    missed: list[TruthObject] = []
    #: what the previous keyframe said at each cell's world place (computed when needed)
    previous_masks: dict[str, NDArray[np.bool_]] | None = None
    for ob in objects:
        if ob.kind == "other":
            continue
        if abs(ob.box[0] - center[0]) >= half or abs(ob.box[1] - center[1]) >= half:
            continue  # centre outside the grid
        if ob.kind == FEW_POINTS:
            counts.moving_few_points += 1
            continue
        m = box_mask(grid, center, grown_boxes(ob.box, margin_m)) & occ
        if ob.kind == "moving":
            counts.moving_seen += 1
            if not m.any():
                counts.moving_unobserved += 1
                continue
            share = st[2][m].sum() / max(float((st[1] + st[2])[m].sum()), 1e-12)
            detected = bool(share >= 0.5)
            counts.moving_detected += int(detected)
            if previous_masks is None:
                previous_masks = previous_state_masks(frame, ctx.previous)
            counts.breakdown.add_mover(
                detected=detected,
                range_m=float(np.hypot(ob.box[0] - center[0], ob.box[1] - center[1])),
                speed_mps=float(np.hypot(*ob.velocity)),
                area_m2=float(m.sum()) * grid.resolution_m**2,
                in_view_s=ob.in_view_s,
                previous_state=mover_previous_state(m, previous_masks),
            )
            if not detected:
                missed.append(ob)
            counts.moving_keyframes_by_vehicle[ob.key] = (
                counts.moving_keyframes_by_vehicle.get(ob.key, 0) + 1
            )
            mv = m & frame.velocity_valid
            if mv.any():
                d = v_world[mv] - ob.velocity
                err = np.linalg.norm(d, axis=1)
                counts.velocity_errors.append(err)
                counts.velocity_errors_dynamic.append(err[dyn[mv]])
                counts.velocity_errors_static.append(err[~dyn[mv]])
                phase = motion_phase(ob.accel_mps2)
                if phase is not None:
                    counts.phase_errors[phase].append(err)
                along = ob.velocity / np.linalg.norm(ob.velocity)  # moving: >= 0.5 m/s
                counts.along_errors.append(d @ along)
                counts.cross_errors.append(np.abs(d @ np.array([-along[1], along[0]])))
                wts = (st[1] + st[2])[mv].astype(np.float64)
                mean = (v_world[mv] * wts[:, None]).sum(0) / wts.sum()
                counts.object_errors.append(float(np.linalg.norm(mean - ob.velocity)))
        else:
            counts.parked_cells += int(m.sum())
            counts.parked_dynamic += int((m & dyn).sum())
    object_boxes = np.array([o.box for o in objects]).reshape(-1, 5)
    static = None
    if static_boxes is not None:
        static = box_mask(grid, center, grown_boxes(static_boxes, margin_m)) & occ
    elif static_outside_m is not None:
        static = occ & ~box_mask(grid, center, grown_boxes(object_boxes, static_outside_m))
    if static is not None:
        counts.static_cells += int(static.sum())
        counts.static_dynamic += int((static & dyn).sum())
        near = box_mask(grid, center, grown_boxes(object_boxes, NEAR_OBJECT_M))
        counts.breakdown.add_static(
            frame, static, ctx.previous, near, ctx.measured, previous_masks=previous_masks
        )
    if pictures is not None:
        false_dynamic = static & dyn if static is not None else np.zeros(grid.shape, bool)
        pictures.offer(ctx.scene, frame, objects, missed, false_dynamic)
    if truth_free:
        every = [o.box for o in objects]
        if static_boxes is not None and len(static_boxes):
            every.extend(list(static_boxes))
        allb = np.array(every).reshape(-1, 5)
        grown_mask = box_mask(grid, center, grown_boxes(allb, margin_m))
        tight = box_mask(grid, center, allb)
        free = st[0] >= 0.5
        counts.occupied_cells += int(occ.sum())
        counts.occupied_in_truth += int((occ & grown_mask).sum())
        counts.free_cells += int(free.sum())
        counts.free_outside_truth += int((free & ~tight).sum())
