"""Semantics sources: registry, the gt oracle, zeros, and a new source plugging in unchanged."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose, GridSpec
from dogm_pipeline.ground_truth import GroundTruthConfig, ego_flat_pose, window_ground_truth
from dogm_pipeline.preprocess import PreprocessConfig
from dogm_pipeline.preprocess.assembly import build_window
from dogm_pipeline.semantics import (
    SemanticsContext,
    SemanticsSource,
    make_semantics_source,
    register_semantics_source,
    semantics_source_names,
)
from dogm_pipeline.sensors.records import SceneRecord
from tests.fixtures.toy import ToyBox, toy_dogm_frame, toy_scene, turning_ego


def _scene() -> SceneRecord:
    ego = turning_ego(7)
    boxes = [
        [ToyBox(instance="a", x_m=ego[2].x_m + 5 + 4 * k * 0.5, y_m=ego[2].y_m + 3)]
        for k in range(7)
    ]
    return toy_scene("s", ego, boxes)


def test_gt_source_is_the_vehicle_grid_of_its_keyframe() -> None:
    scene = _scene()
    ctx = SemanticsContext(ground_truth=GroundTruthConfig())
    gt = make_semantics_source("gt", ctx)
    assert isinstance(gt, SemanticsSource) and gt.name == "gt"
    present = ego_flat_pose(scene.keyframes[2])
    truth = window_ground_truth(scene.keyframes, OUTPUT_GRID, GroundTruthConfig())
    np.testing.assert_array_equal(gt(scene, 2, OUTPUT_GRID, present), truth.vehicle[0])
    # an earlier keyframe's boxes, drawn in the frame of t
    earlier = gt(scene, 1, OUTPUT_GRID, present)
    assert earlier.sum() == pytest.approx(truth.vehicle[0].sum(), rel=0.05)
    assert not np.array_equal(earlier, truth.vehicle[0])
    none = make_semantics_source("none", ctx)
    assert not none(scene, 0, OUTPUT_GRID, present).any()


def test_unknown_source_is_named() -> None:
    with pytest.raises(
        ConfigError, match=r"semantics source 'radar' is unknown; choose one of \['gt', 'lss'"
    ):
        make_semantics_source("radar", SemanticsContext())


@dataclass(frozen=True)
class _Half:
    name: str = "half-test"

    def __call__(
        self, scene: SceneRecord, keyframe_index: int, grid: GridSpec, world_from_grid: FlatPose
    ) -> np.ndarray:
        return np.full(grid.shape, 0.5, np.float32)


def test_a_new_source_plugs_in_without_pipeline_changes() -> None:
    register_semantics_source("half-test", lambda ctx: _Half())
    assert "half-test" in semantics_source_names()
    scene = _scene()
    frames = [
        toy_dogm_frame(k, GridSpec(size_cells=400, resolution_m=0.2)) for k in scene.keyframes
    ]
    config = PreprocessConfig(semantics="half-test")
    window = build_window(
        scene, frames, 0, config, make_semantics_source("half-test", SemanticsContext())
    )
    assert window.inputs.shape == (3, 6, 240, 240)
    np.testing.assert_array_equal(window.inputs[:, 5], 0.5)
    assert PreprocessConfig.from_dict(config.to_dict()) == config
