"""Ground truth of one window in its allo-centric frame: vehicle grids, instances, flows.

Everything is rasterised directly in the target frame (the flat ego pose at the window's
present keyframe t): boxes are moved with ``inv(T_t) @ T_s`` and drawn, never warped rasters.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from data_schemas.v1 import MAX_INSTANCES, PRESENT_INDEX, TARGET_FRAMES, WINDOW_FRAMES
from dogm_pipeline.errors import DogmError
from dogm_pipeline.geometry import FlatPose, GridSpec
from dogm_pipeline.ground_truth.boxes import FlatBoxes, vehicle_boxes
from dogm_pipeline.ground_truth.config import GroundTruthConfig
from dogm_pipeline.ground_truth.raster import rasterize_footprints
from dogm_pipeline.sensors.records import Keyframe


class GroundTruthError(DogmError):
    """The annotations cannot be turned into ground truth (e.g. too many instances)."""


@dataclass(frozen=True, kw_only=True)
class WindowTruth:
    """Ground truth of one window on the output grid.

    Attributes:
        vehicle: (5, H, W) float32 coverage at t..t+4 in [0, 1].
        instance: (5, H, W) int32 window instance id of positive cells, 0 = none.
        flow: (4, 2, H, W) float32 backward flow of t+1..t+4 in cells, grid axes (col, row):
            position at t+k-1 minus position at t+k; 0 where not ``flow_valid``.
        flow_valid: (4, H, W) bool, vehicle cells (coverage > 0) at t+k whose instance is
            annotated at t+k-1.
        instance_dynamic: (MAX_INSTANCES,) bool, mean GT speed over t..t+4 >= threshold.
        instance_tokens: (MAX_INSTANCES,) object array of str, '' for unused slots and slot 0.
    """

    vehicle: NDArray[np.float32]
    instance: NDArray[np.int32]
    flow: NDArray[np.float32]
    flow_valid: NDArray[np.bool_]
    instance_dynamic: NDArray[np.bool_]
    instance_tokens: NDArray[np.object_]


def ego_flat_pose(keyframe: Keyframe) -> FlatPose:
    """Flat world pose of the ego at a keyframe (its LIDAR_TOP ego_pose)."""
    return FlatPose.from_matrix(keyframe.lidar.world_from_ego)


def _near_grid(boxes: FlatBoxes, grid: GridSpec) -> NDArray[np.bool_]:
    reach = 0.5 * grid.length_m + 0.5 * np.hypot(boxes.length_m, boxes.width_m)
    return (np.abs(boxes.center_m[:, 0]) <= reach) & (np.abs(boxes.center_m[:, 1]) <= reach)


def _instance_speeds(
    world: Sequence[FlatBoxes], timestamps_us: Sequence[int], tokens: Sequence[str]
) -> dict[str, float]:
    """Mean GT speed (m/s) over the frames given, from centre displacements between
    consecutive annotated keyframes; the devkit's velocity where only one frame has the box."""
    index = [{t: i for i, t in enumerate(b.instance_tokens)} for b in world]
    out: dict[str, float] = {}
    for tok in tokens:
        speeds = []
        for k in range(1, len(world)):
            a, b = index[k - 1].get(tok), index[k].get(tok)
            if a is None or b is None:
                continue
            dt = (timestamps_us[k] - timestamps_us[k - 1]) * 1e-6
            if dt > 0:
                d = world[k].center_m[b] - world[k - 1].center_m[a]
                speeds.append(float(np.hypot(d[0], d[1]) / dt))
        if not speeds:
            vels = [
                world[k].velocity_mps[i]
                for k in range(len(world))
                if (i := index[k].get(tok)) is not None
            ]
            norms = [float(np.hypot(v[0], v[1])) for v in vels if np.isfinite(v).all()]
            speeds = norms
        out[tok] = float(np.mean(speeds)) if speeds else float("nan")
    return out


def _predecessors(boxes: FlatBoxes, prev: FlatBoxes) -> NDArray[np.int64]:
    """(N,) int64 index in ``prev`` of each box's instance (the last box of that token),
    -1 where the instance is not in ``prev``."""
    prev_index = {t: i for i, t in enumerate(prev.instance_tokens)}
    return np.array([prev_index.get(t, -1) for t in boxes.instance_tokens], np.int64)


def _backward_flow(
    boxes: FlatBoxes,
    prev: FlatBoxes,
    owner: NDArray[np.int32],
    centers: NDArray[np.float64] | None,
    resolution_m: float,
    flow_mode: str,
    out: NDArray[np.float32],
    out_valid: NDArray[np.bool_],
) -> None:
    """Backward flow of the cells each box owns whose instance is in ``prev``: written into
    ``out`` (2, H, W) float32, grid channels (col, row) in cells, and marked in ``out_valid``
    (H, W) bool; every other cell is left alone.

    Args:
        boxes, prev: the boxes at t+k and t+k-1 in the window's frame.
        owner: (H, W) int32 box index of each cell at t+k, -1 = none.
        centers: (H, W, 2) float64 local (x, y) metres of the cell centres (rigid mode only).
    """
    j = _predecessors(boxes, prev)
    cells = owner >= 0
    cells[cells] = j[owner[cells]] >= 0
    if not cells.any():
        return
    out_valid[cells] = True
    i = owner[cells]  # owning box of each flowing cell
    if flow_mode == "centroid":
        d = prev.center_m[j[i]] - boxes.center_m[i]
        dx, dy = d[:, 0], d[:, 1]
    else:
        assert centers is not None
        # np.cos/np.sin of each box's numpy scalar angle (one call per box, not per cell)
        angle = [prev.yaw_rad[j[b]] - boxes.yaw_rad[b] if j[b] >= 0 else 0.0 for b in range(len(j))]
        ca = np.array([np.cos(a) for a in angle], np.float64)[i]
        sa = np.array([np.sin(a) for a in angle], np.float64)[i]
        p = centers[cells]
        q = p - boxes.center_m[i]
        moved = np.stack([ca * q[:, 0] - sa * q[:, 1], sa * q[:, 0] + ca * q[:, 1]], -1)
        moved = moved + prev.center_m[j[i]]
        dx, dy = moved[:, 0] - p[:, 0], moved[:, 1] - p[:, 1]
    # local (dx, dy) metres -> grid channels (col, row) in cells: col along -y, row along -x
    out[0][cells] = -dy / resolution_m
    out[1][cells] = -dx / resolution_m


def window_ground_truth(
    keyframes: Sequence[Keyframe], grid: GridSpec, config: GroundTruthConfig
) -> WindowTruth:
    """Ground truth of a window of 7 keyframes (t-2..t+4) on ``grid`` centred on the ego at t.

    Raises:
        GroundTruthError: more than MAX_INSTANCES - 1 vehicle instances near the grid.
    """
    if len(keyframes) != WINDOW_FRAMES:
        raise ValueError(f"a window has {WINDOW_FRAMES} keyframes, got {len(keyframes)}")
    frame_from_world = ego_flat_pose(keyframes[PRESENT_INDEX]).inverse()
    world = [vehicle_boxes(kf.boxes, config.categories) for kf in keyframes]
    local = [b.in_frame(frame_from_world) for b in world]

    # one id per instance for all 7 frames, in order of first appearance (tokens sorted per frame)
    slot_of: dict[str, int] = {}
    for boxes in local:
        near = _near_grid(boxes, grid)
        for tok in sorted(t for t, n in zip(boxes.instance_tokens, near, strict=True) if n):
            if tok not in slot_of:
                slot_of[tok] = len(slot_of) + 1
    if len(slot_of) >= MAX_INSTANCES:
        raise GroundTruthError(
            f"window at sample {keyframes[PRESENT_INDEX].sample_token} has {len(slot_of)} vehicle "
            f"instances near the grid; at most {MAX_INSTANCES - 1} fit the store's instance slots"
        )
    tokens = np.full(MAX_INSTANCES, "", dtype=object)
    for tok, slot in slot_of.items():
        tokens[slot] = tok

    h, w = grid.shape
    n_targets = TARGET_FRAMES
    vehicle = np.zeros((n_targets, h, w), np.float32)
    instance = np.zeros((n_targets, h, w), np.int32)
    flow = np.zeros((n_targets - 1, 2, h, w), np.float32)
    flow_valid = np.zeros((n_targets - 1, h, w), bool)
    centers = grid.cell_centers_local() if config.flow_mode == "rigid" else None
    res = grid.resolution_m
    for k in range(n_targets):
        boxes = local[PRESENT_INDEX + k]
        fp = rasterize_footprints(boxes, grid, config.supersample)
        vehicle[k] = fp.coverage
        box_slot = np.array([slot_of.get(t, 0) for t in boxes.instance_tokens] + [0], np.int32)
        owner_slot = box_slot[fp.owner]  # owner -1 picks the trailing 0
        instance[k] = np.where(fp.coverage >= config.positive_coverage, owner_slot, 0)
        if k == 0:
            continue
        prev = local[PRESENT_INDEX + k - 1]
        _backward_flow(
            boxes, prev, fp.owner, centers, res, config.flow_mode, flow[k - 1], flow_valid[k - 1]
        )

    horizon = slice(PRESENT_INDEX, WINDOW_FRAMES)
    speeds = _instance_speeds(
        world[horizon], [kf.timestamp_us for kf in keyframes[horizon]], list(slot_of)
    )
    dynamic = np.zeros(MAX_INSTANCES, bool)
    for tok, slot in slot_of.items():
        speed = speeds[tok]
        dynamic[slot] = bool(np.isfinite(speed) and speed >= config.dynamic_speed_mps)
    return WindowTruth(
        vehicle=vehicle,
        instance=instance,
        flow=flow,
        flow_valid=flow_valid,
        instance_dynamic=dynamic,
        instance_tokens=tokens,
    )


@dataclass(frozen=True, kw_only=True)
class FrameTruth:
    """Ground truth of one keyframe on a grid at a given pose (e.g. the filter grid).

    Attributes:
        vehicle: (H, W) float32 coverage in [0, 1].
        instance: (H, W) int32 id (``instance_ids`` of the box's token) of positive cells.
    """

    vehicle: NDArray[np.float32]
    instance: NDArray[np.int32]


def frame_ground_truth(
    keyframe: Keyframe,
    grid: GridSpec,
    world_from_grid: FlatPose,
    instance_ids: dict[str, int],
    config: GroundTruthConfig,
) -> FrameTruth:
    """Vehicle coverage and instance ids of one keyframe on ``grid`` placed at ``world_from_grid``.

    Instances missing from ``instance_ids`` get id 0.
    """
    boxes = vehicle_boxes(keyframe.boxes, config.categories).in_frame(world_from_grid.inverse())
    fp = rasterize_footprints(boxes, grid, config.supersample)
    ids = np.array([instance_ids.get(t, 0) for t in boxes.instance_tokens] + [0], np.int32)
    inst = np.where(fp.coverage >= config.positive_coverage, ids[fp.owner], 0).astype(np.int32)
    return FrameTruth(vehicle=fp.coverage, instance=inst)


def vehicle_coverage(
    keyframe: Keyframe, grid: GridSpec, world_from_grid: FlatPose, config: GroundTruthConfig
) -> NDArray[np.float32]:
    """(H, W) float32 vehicle coverage of a keyframe's boxes on a grid at ``world_from_grid``."""
    boxes = vehicle_boxes(keyframe.boxes, config.categories).in_frame(world_from_grid.inverse())
    return rasterize_footprints(boxes, grid, config.supersample).coverage
