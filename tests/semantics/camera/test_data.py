"""Targets: a box at a known ego position lands in the BEV cells CONVENTIONS.md §2 gives
(rows back, columns right), in the keyframe's flat ego frame."""

from __future__ import annotations

import math

import numpy as np

from dogm_pipeline.geometry import FlatPose
from dogm_pipeline.semantics.camera.data import keyframe_target
from dogm_pipeline.semantics.camera.presets import camera_preset
from tests.fixtures.toy import ToyBox, toy_keyframe


def test_a_box_lands_in_the_cells_the_conventions_give() -> None:
    run = camera_preset("tiny")  # 100 cells of 1 m
    ego = FlatPose(x_m=200.0, y_m=-40.0, yaw_rad=math.pi / 2)  # facing world +y
    # 12 m ahead and 6 m to the right of the ego: world (200 + 6, -40 + 12); a 4 x 2 m box
    # along the ego's heading; a truck is counted, a pedestrian is not
    boxes = [
        ToyBox(instance="car", x_m=206.0, y_m=-28.0, yaw_rad=math.pi / 2, length_m=4.0),
        ToyBox(instance="walker", x_m=190.0, y_m=-40.0, category="human.pedestrian.adult"),
    ]
    target = keyframe_target(toy_keyframe("s", 0, ego, boxes), run)
    assert target.shape == (100, 100) and set(np.unique(target)) <= {0.0, 1.0}
    rows, cols = np.nonzero(target)
    # x = 50 - (r + 0.5) in [10, 14] -> r in 36..39; y = 50 - (c + 0.5) in [-7, -5] -> c 55..56
    assert sorted(set(rows.tolist())) == [36, 37, 38, 39]
    assert sorted(set(cols.tolist())) == [55, 56]
    assert target.sum() == 8


def test_fiery_visibility_leaves_out_the_boxes_seen_too_little() -> None:
    """min_visibility 2 (FIERY) draws the boxes of level >= 2 and those without a level;
    1 (LSS) draws every box."""
    import dataclasses

    import pytest

    from dogm_pipeline.errors import ConfigError
    from dogm_pipeline.semantics.camera import EvalConfig
    from dogm_pipeline.semantics.camera.config import CameraRunConfig

    lss = camera_preset("tiny")
    fiery = dataclasses.replace(lss, min_visibility=2)
    ego = FlatPose(x_m=0.0, y_m=0.0, yaw_rad=0.0)
    boxes = [
        ToyBox(instance="hidden", x_m=10.0, y_m=0.0, visibility_level=1),
        ToyBox(instance="half", x_m=-10.0, y_m=0.0, visibility_level=2),
        ToyBox(instance="unknown", x_m=0.0, y_m=10.0),
    ]
    every = keyframe_target(toy_keyframe("s", 0, ego, boxes), lss)
    seen = keyframe_target(toy_keyframe("s", 0, ego, boxes), fiery)
    alone = keyframe_target(toy_keyframe("s", 0, ego, boxes[1:]), lss)
    assert every.sum() > seen.sum() > 0
    np.testing.assert_array_equal(seen, alone)  # exactly the level-1 box is gone
    assert "FIERY" in fiery.visibility_convention() and "LSS" in lss.visibility_convention()
    old_run = {k: v for k, v in lss.to_dict().items() if k != "min_visibility"}
    assert CameraRunConfig.from_dict(old_run) == lss  # a run made before the option
    assert CameraRunConfig.from_json(fiery.to_json()) == fiery
    refused = "min_visibility must be one of nuScenes' visibility levels"
    with pytest.raises(ConfigError, match=refused):
        dataclasses.replace(lss, min_visibility=0)
    with pytest.raises(ConfigError, match=refused):
        EvalConfig(min_visibility=5)
