"""Property tests (hypothesis) of the ground truth: any ego pose, any box motion."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose
from dogm_pipeline.ground_truth import GroundTruthConfig, window_ground_truth
from tests.fixtures.toy import ToyBox, toy_scene

DT = 0.5


@settings(max_examples=30, deadline=None)
@given(
    ego_yaw=st.floats(-math.pi, math.pi),
    box_yaw=st.floats(-math.pi, math.pi),
    vx=st.floats(-12, 12),
    vy=st.floats(-12, 12),
    x=st.floats(-10, 10),
    y=st.floats(-10, 10),
    length=st.floats(3.0, 8.0),
    width=st.floats(1.5, 2.8),
)
# a box that leaves the turned grid while its world offset stays under 30 m (found by CI)
@example(ego_yaw=1.0, box_yaw=0.0, vx=11.0, vy=-6.0, x=3.0, y=-3.0, length=3.0, width=2.0)
def test_centroid_flow_is_the_displacement_and_coverage_the_area(
    ego_yaw: float,
    box_yaw: float,
    vx: float,
    vy: float,
    x: float,
    y: float,
    length: float,
    width: float,
) -> None:
    ego = FlatPose(x_m=50.0, y_m=-20.0, yaw_rad=ego_yaw)
    boxes = [
        [
            ToyBox(
                instance="v",
                x_m=ego.x_m + x + vx * DT * (k - 2),
                y_m=ego.y_m + y + vy * DT * (k - 2),
                yaw_rad=box_yaw,
                length_m=length,
                width_m=width,
            )
        ]
        for k in range(7)
    ]
    gt = window_ground_truth(
        toy_scene("p", [ego] * 7, boxes).keyframes, OUTPUT_GRID, GroundTruthConfig()
    )
    c, s = math.cos(-ego_yaw), math.sin(-ego_yaw)
    dx, dy = c * (-vx * DT) - s * (-vy * DT), s * (-vx * DT) + c * (-vy * DT)
    expected = np.array([-dy, -dx]) / OUTPUT_GRID.resolution_m
    area_cells = length * width / OUTPUT_GRID.resolution_m**2
    for k in range(5):
        inside = gt.vehicle[k].sum()
        # boxes can leave the 60 m grid at high speed; when fully inside the area is kept
        # the grid is turned with the ego: test the centre in the ego frame, not the world's
        wx, wy = x + vx * DT * k, y + vy * DT * k
        centre = np.array([c * wx - s * wy, s * wx + c * wy])
        if np.abs(centre).max() + 0.5 * math.hypot(length, width) < 30.0:
            assert abs(inside - area_cells) <= 0.04 * area_cells + 2
    for k in range(4):
        valid = gt.flow_valid[k]
        if valid.any():
            np.testing.assert_allclose(
                gt.flow[k][:, valid].T, np.broadcast_to(expected, (valid.sum(), 2)), atol=1e-4
            )
        assert not gt.flow[k][:, ~valid].any()
    speed = math.hypot(vx, vy)
    if abs(speed - 0.5) > 1e-6 and gt.instance.any():
        assert bool(gt.instance_dynamic[1]) == (speed >= 0.5)
