"""The arrays of a store from a scene's DOGM frames and annotations: its windows in the
allo-centric frame, and its per-keyframe arrays in the filter's frame."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from data_schemas import v1
from dogm_pipeline.allocentric import DogmGrid, window_inputs
from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose, GridSpec
from dogm_pipeline.ground_truth import (
    FrameTruth,
    GroundTruthConfig,
    WindowTruth,
    ego_flat_pose,
    frame_ground_truth,
    vehicle_boxes,
    window_ground_truth,
)
from dogm_pipeline.preprocess.clock import stage
from dogm_pipeline.preprocess.config import PreprocessConfig
from dogm_pipeline.semantics import SemanticsSource
from dogm_pipeline.sensors.records import SceneRecord
from dogm_pipeline.storage import WindowArrays


def _pose_array(p: FlatPose) -> list[float]:
    return [p.x_m, p.y_m, p.yaw_rad]


def _object(values: Sequence[str]) -> NDArray[np.object_]:
    out = np.empty(len(values), dtype=object)
    out[:] = list(values)
    return out


def window_truth(
    scene: SceneRecord, window_in_scene: int, config: GroundTruthConfig
) -> WindowTruth:
    """Ground truth of window number ``window_in_scene`` of a scene on the output grid."""
    keyframes = [scene.keyframes[i] for i in v1.window_keyframes(window_in_scene)]
    return window_ground_truth(keyframes, OUTPUT_GRID, config)


def window_truth_arrays(truth: WindowTruth) -> dict[str, NDArray[Any]]:
    """The ground truth of a window by its ``windows/`` array names."""
    return {
        "vehicle": truth.vehicle,
        "flow": truth.flow,
        "flow_valid": truth.flow_valid,
        "instance": truth.instance,
        "instance_dynamic": truth.instance_dynamic,
        "instance_token": truth.instance_tokens,
    }


def build_window(
    scene: SceneRecord,
    frames: Mapping[int, DogmGrid] | Sequence[DogmGrid],
    window_in_scene: int,
    config: PreprocessConfig,
    semantics: SemanticsSource,
) -> WindowArrays:
    """Arrays of window ``window_in_scene`` of a scene from its DOGM frames, by keyframe index
    (only its input keyframes t-2..t are read)."""
    indices = v1.window_keyframes(window_in_scene)
    kf = [scene.keyframes[i] for i in indices]
    present = ego_flat_pose(kf[v1.PRESENT_INDEX])
    inputs_at = indices[: v1.INPUT_FRAMES]
    with stage("semantics"):
        sem = [semantics(scene, i, OUTPUT_GRID, present) for i in inputs_at]
    with stage("allocentric"):
        inputs = window_inputs([frames[i] for i in inputs_at], present, sem, config.allocentric)
    with stage("ground_truth"):
        truth = window_ground_truth(kf, OUTPUT_GRID, config.ground_truth)
    return WindowArrays(
        inputs=inputs,
        **window_truth_arrays(truth),
        sample_token=_object([k.sample_token for k in kf]),
        timestamp_us=np.array([k.timestamp_us for k in kf], np.int64),
        frame_pose=np.array([_pose_array(ego_flat_pose(k)) for k in kf], np.float64),
    )


def scene_instance_tokens(scene: SceneRecord, config: GroundTruthConfig) -> list[str]:
    """Vehicle instance tokens of a scene in order of first appearance (id = index + 1)."""
    tokens: list[str] = []
    for k in scene.keyframes:
        for t in vehicle_boxes(k.boxes, config.categories).instance_tokens:
            if t not in tokens:
                tokens.append(t)
    return tokens


def scene_instance_ids(
    scene: SceneRecord, config: GroundTruthConfig
) -> tuple[list[str], dict[str, int]]:
    """The scene's vehicle instance tokens and their 1-based ids."""
    tokens = scene_instance_tokens(scene, config)
    return tokens, {t: i + 1 for i, t in enumerate(tokens)}


def scene_frame_truth(
    scene: SceneRecord, grids: Sequence[tuple[GridSpec, FlatPose]], config: GroundTruthConfig
) -> tuple[list[str], list[FrameTruth]]:
    """Scene instance tokens and each keyframe's ground truth on its filter grid."""
    tokens, ids = scene_instance_ids(scene, config)
    truths = [
        frame_ground_truth(k, g, pose, ids, config)
        for k, (g, pose) in zip(scene.keyframes, grids, strict=True)
    ]
    return tokens, truths


def scene_truth_arrays(
    scene: SceneRecord, grids: Sequence[tuple[GridSpec, FlatPose]], config: GroundTruthConfig
) -> dict[str, Any]:
    """The ground truth of a scene on its filter grids by its ``scenes/<name>/`` array names
    (``vehicle`` and ``instance`` as lists of their keyframes' arrays)."""
    tokens, truths = scene_frame_truth(scene, grids, config)
    return {
        "vehicle": [t.vehicle for t in truths],
        "instance": [t.instance for t in truths],
        "instance_token": _object(tokens),
    }


def keyframe_scene_arrays(frame: Any, truth: FrameTruth) -> dict[str, NDArray[Any]]:
    """One keyframe's share of the ``scenes/<name>/`` arrays with a keyframe axis: its DOGM
    (a :class:`~dogm_pipeline.filter.DogmFrame`) and its ground truth on the filter grid."""
    return {
        "states": frame.states,
        "velocity": frame.velocity,
        "velocity_cov": frame.velocity_cov,
        "velocity_valid": frame.velocity_valid,
        "vehicle": truth.vehicle,
        "instance": truth.instance,
    }


def scene_whole_arrays(
    scene: SceneRecord, grid_poses: Sequence[FlatPose], tokens: Sequence[str], grid: GridSpec
) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    """The ``scenes/<name>/`` arrays without grids (poses, stamps, tokens) and the scene's
    attributes, once its keyframes' grid poses are known."""
    arrays = {
        "instance_token": _object(tokens),
        "grid_pose": np.array([_pose_array(p) for p in grid_poses], np.float64).reshape(
            -1, len(v1.POSE_FIELDS)
        ),
        "ego_pose": np.array(
            [_pose_array(ego_flat_pose(k)) for k in scene.keyframes], np.float64
        ).reshape(-1, len(v1.POSE_FIELDS)),
        "timestamp_us": np.array([k.timestamp_us for k in scene.keyframes], np.int64),
        "sample_token": _object([k.sample_token for k in scene.keyframes]),
    }
    attributes = {
        "grid_size_cells": grid.size_cells,
        "grid_resolution_m": grid.resolution_m,
        "lidar_rate": scene.lidar_rate,
        "num_lidar_sweeps": len(scene.lidar),
    }
    return arrays, attributes
