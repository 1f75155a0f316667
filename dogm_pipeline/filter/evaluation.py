"""Accuracy of the filter against truth (``dogm eval-filter``).

Synthetic worlds: against ``synthetic_truth/<scene>.npz``. Real data: against the keyframe
annotations (moving vehicles: >= 20 LiDAR points, devkit velocity >= 0.5 m/s; parked
vehicles: attribute ``vehicle.parked``). Only keyframes after an object's first second in
view count (in view: synthetic, its footprint holds an occupied cell of the output; real, the
annotation has >= 1 LiDAR point).

Definitions (objects whose centre lies in the grid; cells in the filter grid; a cell is *occupied* when P_S + P_D >= 0.5 and
*dynamic* when P_D > P_S; box footprints are grown by ``margin_m`` for occupied cells,
since LiDAR evidence spreads past the box edge):
    dynamic_detection_rate: of moving-vehicle keyframes with >= 1 occupied footprint cell
        (observed; the others are reported as ``moving_vehicle_keyframes_unobserved``), the
        fraction whose occupied cells have a dynamic share sum(P_D) / sum(P_S + P_D) >= 0.5;
    velocity_error_median_mps: median |v_cell - v_truth| over the occupied, velocity-valid
        footprint cells of moving vehicles;
    velocity_error_along_median_mps: over the same cells, the signed median of the error's
        component along the truth's direction of motion (< 0: the cells are slower than the
        vehicle, e.g. lagging an acceleration); velocity_error_cross_median_mps: the median
        absolute component across it;
    object_velocity_error_median_mps: median over the moving-vehicle keyframes with such
        cells of |occupancy-weighted mean cell velocity - v_truth| (the vehicle as a whole:
        a velocity shear along the footprint cancels here, a bias does not);
    velocity_error_median_{steady,accelerating,braking}_mps: velocity_error_median_mps over
        the keyframes where the vehicle's speed changes by less than ACCEL_THRESHOLD_MPS2 /
        speeds up / slows down by more (the rate of change of the truth speed, a central
        difference over +- ACCEL_WINDOW_S; NaN where no keyframe is in that phase), over
        velocity_cells_{steady,accelerating,braking} cells;
    parked_false_dynamic_rate: dynamic fraction of the occupied footprint cells of parked
        vehicles;
    static_false_dynamic_rate: dynamic fraction of occupied static-world cells (synthetic:
        inside static boxes; real: outside every annotation box grown by 1 m);
    occupied_agreement / free_agreement (synthetic): fraction of occupied cells inside a
        (grown) truth footprint / of free cells (P_F >= 0.5) outside every truth footprint.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.categories import VEHICLE_CATEGORIES
from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.errors import FilterError
from dogm_pipeline.filter.frames import DogmFrame, iter_scene
from dogm_pipeline.filter.perfect_sensor import box_mask
from dogm_pipeline.geometry import grid_channels_to_world_vectors
from dogm_pipeline.sensors.records import SceneRecord

MOVING_SPEED_MPS = 0.5
MIN_LIDAR_POINTS = 20
FIRST_SECOND_US = 1_000_000
#: motion phases of the velocity error: |d speed / dt| below this is steady, m/s^2
ACCEL_THRESHOLD_MPS2 = 0.5
#: half-width of the central difference that gives d speed / dt, seconds
ACCEL_WINDOW_S = 0.5
PHASES = ("steady", "accelerating", "braking")


@dataclass
class EvalCounts:
    """Pooled counts over scenes; :meth:`report` turns them into the rates."""

    moving_seen: int = 0
    moving_detected: int = 0
    moving_unobserved: int = 0
    velocity_errors: list[NDArray[np.float64]] = field(default_factory=list)
    along_errors: list[NDArray[np.float64]] = field(default_factory=list)
    cross_errors: list[NDArray[np.float64]] = field(default_factory=list)
    object_errors: list[float] = field(default_factory=list)
    phase_errors: dict[str, list[NDArray[np.float64]]] = field(
        default_factory=lambda: {p: [] for p in PHASES}
    )
    parked_cells: int = 0
    parked_dynamic: int = 0
    static_cells: int = 0
    static_dynamic: int = 0
    occupied_cells: int = 0
    occupied_in_truth: int = 0
    free_cells: int = 0
    free_outside_truth: int = 0
    keyframes: int = 0
    scenes: list[str] = field(default_factory=list)

    def report(self) -> dict[str, Any]:
        def rate(a: int, b: int) -> float:
            return float(a / b) if b else float("nan")

        def median(parts: list[NDArray[np.float64]]) -> float:
            return float(np.median(np.concatenate(parts))) if parts else float("nan")

        def cells(parts: list[NDArray[np.float64]]) -> int:
            return int(sum(e.size for e in parts))

        return {
            "dynamic_detection_rate": rate(
                self.moving_detected, self.moving_seen - self.moving_unobserved
            ),
            "velocity_error_median_mps": median(self.velocity_errors),
            "velocity_error_along_median_mps": median(self.along_errors),
            "velocity_error_cross_median_mps": median(self.cross_errors),
            "object_velocity_error_median_mps": (
                float(np.median(self.object_errors)) if self.object_errors else float("nan")
            ),
            **{f"velocity_error_median_{p}_mps": median(self.phase_errors[p]) for p in PHASES},
            **{f"velocity_cells_{p}": cells(self.phase_errors[p]) for p in PHASES},
            "parked_false_dynamic_rate": rate(self.parked_dynamic, self.parked_cells),
            "static_false_dynamic_rate": rate(self.static_dynamic, self.static_cells),
            "occupied_agreement": rate(self.occupied_in_truth, self.occupied_cells),
            "free_agreement": rate(self.free_outside_truth, self.free_cells),
            "moving_vehicle_keyframes": self.moving_seen,
            "moving_vehicle_keyframes_unobserved": self.moving_unobserved,
            "velocity_cells": cells(self.velocity_errors),
            "parked_cells": self.parked_cells,
            "static_cells": self.static_cells,
            "keyframes": self.keyframes,
            "scenes": list(self.scenes),
        }


def _phase(accel_mps2: float) -> str | None:
    if not math.isfinite(accel_mps2):
        return None
    if accel_mps2 >= ACCEL_THRESHOLD_MPS2:
        return "accelerating"
    if accel_mps2 <= -ACCEL_THRESHOLD_MPS2:
        return "braking"
    return "steady"


def _speed_rate(times_s: NDArray[np.float64], speeds: NDArray[np.float64], t_s: float) -> float:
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


def _grown(boxes: NDArray[np.float64], margin_m: float) -> NDArray[np.float64]:
    b = np.array(boxes, dtype=np.float64).reshape(-1, 5)
    b[:, 3:5] += 2 * margin_m
    return b


@dataclass(frozen=True)
class _Obj:
    box: NDArray[np.float64]  # (5,) x, y, yaw, length, width (world)
    velocity: NDArray[np.float64]  # (2,) world m/s
    kind: str  # "moving", "parked", "other"
    key: str
    #: d speed / dt of the truth, m/s^2 (NaN: unknown)
    accel_mps2: float = float("nan")


def _score_frame(
    frame: DogmFrame,
    objects: Sequence[_Obj],
    static_boxes: NDArray[np.float64] | None,
    counts: EvalCounts,
    margin_m: float,
    *,
    truth_free: bool,
) -> None:
    grid = frame.grid
    center = (frame.grid_pose.x_m, frame.grid_pose.y_m)
    st = frame.states
    occ = (st[1] + st[2]) >= 0.5
    dyn = st[2] > st[1]
    v_world = grid_channels_to_world_vectors(np.moveaxis(frame.velocity, 0, -1), 0.0)
    counts.keyframes += 1
    half = 0.5 * grid.length_m
    for ob in objects:
        if ob.kind == "other":
            continue
        if abs(ob.box[0] - center[0]) >= half or abs(ob.box[1] - center[1]) >= half:
            continue  # centre outside the grid
        m = box_mask(grid, center, _grown(ob.box, margin_m)) & occ
        if ob.kind == "moving":
            counts.moving_seen += 1
            if not m.any():
                counts.moving_unobserved += 1
                continue
            share = st[2][m].sum() / max(float((st[1] + st[2])[m].sum()), 1e-12)
            counts.moving_detected += int(share >= 0.5)
            mv = m & frame.velocity_valid
            if mv.any():
                d = v_world[mv] - ob.velocity
                counts.velocity_errors.append(np.linalg.norm(d, axis=1))
                phase = _phase(ob.accel_mps2)
                if phase is not None:
                    counts.phase_errors[phase].append(counts.velocity_errors[-1])
                along = ob.velocity / np.linalg.norm(ob.velocity)  # moving: >= 0.5 m/s
                counts.along_errors.append(d @ along)
                counts.cross_errors.append(np.abs(d @ np.array([-along[1], along[0]])))
                wts = (st[1] + st[2])[mv].astype(np.float64)
                mean = (v_world[mv] * wts[:, None]).sum(0) / wts.sum()
                counts.object_errors.append(float(np.linalg.norm(mean - ob.velocity)))
        else:
            counts.parked_cells += int(m.sum())
            counts.parked_dynamic += int((m & dyn).sum())
    if static_boxes is not None:
        sm = box_mask(grid, center, _grown(static_boxes, margin_m)) & occ
        counts.static_cells += int(sm.sum())
        counts.static_dynamic += int((sm & dyn).sum())
    if truth_free:
        every = [o.box for o in objects]
        if static_boxes is not None and len(static_boxes):
            every.extend(list(static_boxes))
        allb = np.array(every).reshape(-1, 5)
        grown_mask = box_mask(grid, center, _grown(allb, margin_m))
        tight = box_mask(grid, center, allb)
        free = st[0] >= 0.5
        counts.occupied_cells += int(occ.sum())
        counts.occupied_in_truth += int((occ & grown_mask).sum())
        counts.free_cells += int(free.sum())
        counts.free_outside_truth += int((free & ~tight).sum())


def score_synthetic(
    frames: Iterable[DogmFrame], truth_path: Path, counts: EvalCounts, margin_m: float = 0.3
) -> None:
    """Add one synthetic scene's frames (in time order; any iterable, read once) to
    ``counts`` (truth file of synthetic/writer)."""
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
        for j in np.flatnonzero(present[ti] & (first_us == never)):
            box = np.array([pose[ti, j, 0], pose[ti, j, 1], pose[ti, j, 2], size[j, 1], size[j, 0]])
            if (box_mask(fr.grid, center, _grown(box, margin_m)) & occ).any():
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
            if is_vehicle and old and bool(parked[j]):
                kind = "parked"
            elif is_vehicle and old and speed >= MOVING_SPEED_MPS:
                kind = "moving"
            accel = float("nan")
            if kind == "moving":
                here = present[:, j]
                accel = _speed_rate(times_s[here], speeds[here, j], float(times_s[ti]))
            objs.append(
                _Obj(
                    box=box,
                    velocity=vel[ti, j].astype(np.float64),
                    kind=kind,
                    key=str(j),
                    accel_mps2=accel,
                )
            )
        _score_frame(fr, objs, static_boxes, counts, margin_m, truth_free=True)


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
                elif np.isfinite(v).all() and math.hypot(*v) >= MOVING_SPEED_MPS:
                    kind = "moving"
            accel = float("nan")
            if kind == "moving" and b.instance_token in track:
                tv = np.array(track[b.instance_token], dtype=np.float64)
                accel = _speed_rate(tv[:, 0], tv[:, 1], (fr.timestamp_us - t_first) * 1e-6)
            objs.append(
                _Obj(
                    box=box,
                    velocity=np.nan_to_num(v),
                    kind=kind,
                    key=b.instance_token,
                    accel_mps2=accel,
                )
            )
        _score_frame(fr, objs, None, counts, margin_m, truth_free=False)
        # static world: occupied cells outside every (grown by 1 m) annotation box
        grid = fr.grid
        center = (fr.grid_pose.x_m, fr.grid_pose.y_m)
        st = fr.states
        occ = (st[1] + st[2]) >= 0.5
        boxes = _grown(np.array(every).reshape(-1, 5), 1.0) if every else np.zeros((0, 5))
        outside = occ & ~box_mask(grid, center, boxes)
        counts.static_cells += int(outside.sum())
        counts.static_dynamic += int((outside & (st[2] > st[1])).sum())


def evaluate_dataset(
    dataroot: Path,
    version: str,
    config: FilterConfig,
    *,
    scenes: Sequence[str] | None = None,
    on_scene: Callable[[str, int, int], None] | None = None,
) -> dict[str, Any]:
    """Run the filter on the scenes of a dataroot and score it; returns the report dict."""
    from dogm_pipeline.sensors.nuscenes_reader import NuScenesReader

    reader = NuScenesReader(dataroot, version)
    names = list(scenes) if scenes else reader.scene_names()
    truth_dir = Path(dataroot) / "synthetic_truth"
    synthetic = truth_dir.is_dir()
    counts = EvalCounts()
    for i, name in enumerate(names):
        scene = reader.scene(name)
        frames = iter_scene(scene, config)  # scored as they come, not kept
        if synthetic:
            score_synthetic(frames, truth_dir / f"{name}.npz", counts)
        else:
            score_annotations(frames, scene, counts)
        counts.scenes.append(name)
        if on_scene is not None:
            on_scene(name, i, len(names))
    report = counts.report()
    report["truth"] = "synthetic_truth" if synthetic else "annotations"
    report["lidar_rate"] = scene.lidar_rate if names else ""
    return report
