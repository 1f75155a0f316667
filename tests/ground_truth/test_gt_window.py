"""Ground truth of windows: coverage, instance ids, flows (centroid and rigid), dynamic flags."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose, GridSpec
from dogm_pipeline.ground_truth import (
    GroundTruthConfig,
    rasterize_footprints,
    vehicle_boxes,
    window_ground_truth,
)
from predictor.warp import backward_warp_numpy, flow_cells_to_normalised
from tests.fixtures.toy import ToyBox, toy_scene, turning_ego

DT = 0.5


def _static_ego(n: int, yaw: float = 0.0) -> list[FlatPose]:
    return [FlatPose(x_m=10.0, y_m=20.0, yaw_rad=yaw)] * n


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    pa, pb = a >= 0.5, b >= 0.5
    return float((pa & pb).sum() / max((pa | pb).sum(), 1))


@pytest.mark.parametrize("ego_yaw", [0.0, 0.7, math.pi / 2])
def test_box_at_known_velocity_gives_its_displacement_in_cells(ego_yaw: float) -> None:
    vx, vy = 6.0, -2.0
    boxes = [
        [ToyBox(instance="car", x_m=12.0 + vx * DT * k, y_m=18.0 + vy * DT * k, yaw_rad=0.3)]
        for k in range(7)
    ]
    scene = toy_scene("s", _static_ego(7, ego_yaw), boxes)
    gt = window_ground_truth(scene.keyframes, OUTPUT_GRID, GroundTruthConfig())
    # backward displacement (prev - cur) in the ego frame, then grid channels (col, row)
    c, s = math.cos(-ego_yaw), math.sin(-ego_yaw)
    dx_local, dy_local = c * (-vx * DT) - s * (-vy * DT), s * (-vx * DT) + c * (-vy * DT)
    expected = np.array([-dy_local, -dx_local]) / OUTPUT_GRID.resolution_m
    for k in range(4):
        valid = gt.flow_valid[k]
        assert valid.sum() > 100
        np.testing.assert_allclose(
            gt.flow[k][:, valid].T, np.broadcast_to(expected, (valid.sum(), 2)), atol=1e-4
        )
        assert not gt.flow[k][:, ~valid].any()
    assert gt.instance_dynamic[1]  # 6.3 m/s


def test_coverage_is_exact_for_a_cell_aligned_box() -> None:
    grid = GridSpec(size_cells=40, resolution_m=0.25)
    # a 2 m x 1 m box centred between cell corners: covers exactly 8 x 4 cells
    b = vehicle_boxes([], ())
    boxes = type(b)(
        center_m=np.array([[0.0, 0.0]]),
        yaw_rad=np.array([0.0]),
        length_m=np.array([2.0]),
        width_m=np.array([1.0]),
        velocity_mps=np.zeros((1, 2)),
        instance_tokens=("a",),
    )
    fp = rasterize_footprints(boxes, grid, supersample=4)
    assert fp.coverage.sum() == pytest.approx(32.0)
    assert set(np.unique(fp.coverage)) == {0.0, 1.0}
    # rotated by 30 degrees the area is kept within the sub-sample step
    rot = type(b)(**{**boxes.__dict__, "yaw_rad": np.array([0.5])})
    fp = rasterize_footprints(rot, grid, supersample=8)
    assert fp.coverage.sum() * 0.0625 == pytest.approx(2.0, rel=0.03)
    assert 0 < fp.coverage[(fp.coverage > 0) & (fp.coverage < 1)].size


def _warp_iou(gt, k: int) -> float:
    """IoU of warp(Y_{t+k}, F_{t+k+1}) against Y_{t+k+1} (k = 0..3).

    GT flow exists only on the vehicle cells of t+k+1 (elsewhere it is 0 and masked, so the
    warp copies the old grid there by construction): the warp is compared on those cells.
    """
    src = gt.vehicle[k][None, None].astype(np.float64)
    flow = flow_cells_to_normalised(gt.flow[k][None].astype(np.float64))
    warped = backward_warp_numpy(src, flow)[0, 0] * gt.flow_valid[k]
    return _iou(warped, gt.vehicle[k + 1])


def test_warp_of_previous_target_reproduces_next_on_translating_vehicles() -> None:
    rng = np.random.default_rng(3)
    ego = turning_ego(7)
    n = 8
    start = rng.uniform(-20, 20, (n, 2)) + np.array([ego[2].x_m, ego[2].y_m])
    vel = rng.uniform(-9, 9, (n, 2))
    yaw = np.arctan2(vel[:, 1], vel[:, 0])
    boxes = [
        [
            ToyBox(
                instance=f"v{i}",
                x_m=start[i, 0] + vel[i, 0] * DT * k,
                y_m=start[i, 1] + vel[i, 1] * DT * k,
                yaw_rad=yaw[i],
            )
            for i in range(n)
        ]
        for k in range(7)
    ]
    gt = window_ground_truth(toy_scene("s", ego, boxes).keyframes, OUTPUT_GRID, GroundTruthConfig())
    for k in range(4):
        assert _warp_iou(gt, k) > 0.95


def _turning_boxes(n_frames: int, yaw_rate: float) -> list[list[ToyBox]]:
    radius, speed = 12.0, 7.0
    out = []
    for k in range(n_frames):
        a = speed / radius * DT * k * math.copysign(1.0, yaw_rate)
        out.append(
            [
                ToyBox(
                    instance="bus",
                    x_m=10.0 + radius * math.sin(abs(a)),
                    y_m=20.0 + radius * (1 - math.cos(a)),
                    yaw_rad=a,
                    length_m=11.0,
                    width_m=2.8,
                    category="vehicle.bus.rigid",
                )
            ]
        )
    return out


def test_rigid_flow_reproduces_turning_vehicles() -> None:
    boxes = _turning_boxes(7, 0.58)
    keyframes = toy_scene("s", _static_ego(7, 0.2), boxes).keyframes
    rigid = window_ground_truth(keyframes, OUTPUT_GRID, GroundTruthConfig(flow_mode="rigid"))
    centroid = window_ground_truth(keyframes, OUTPUT_GRID, GroundTruthConfig(flow_mode="centroid"))
    for k in range(4):
        assert _warp_iou(rigid, k) > 0.95
    # the centroid flow ignores the rotation: visibly worse on an 11 m bus turning 17 deg per step
    assert np.mean([_warp_iou(centroid, k) for k in range(4)]) < np.mean(
        [_warp_iou(rigid, k) for k in range(4)]
    )


def test_instance_ids_are_stable_and_dynamic_flags_follow_mean_speed() -> None:
    speeds = {"slow": 0.4, "fast": 0.6, "parked": 0.0}
    boxes = [
        [
            ToyBox(instance=name, x_m=10.0 + 8.0 * i + v * DT * k, y_m=15.0)
            for i, (name, v) in enumerate(speeds.items())
        ]
        for k in range(7)
    ]
    boxes[0].append(
        ToyBox(instance="gone", x_m=0.0, y_m=30.0)
    )  # only at t-2: gets an id, never drawn
    gt = window_ground_truth(
        toy_scene("s", _static_ego(7), boxes).keyframes, OUTPUT_GRID, GroundTruthConfig()
    )
    tokens = list(gt.instance_tokens)
    assert tokens[0] == ""
    slots = {name: tokens.index(name) for name in speeds}
    for k in range(5):
        assert set(np.unique(gt.instance[k])) == {0, *slots.values()}
    assert not gt.instance_dynamic[slots["slow"]]
    assert gt.instance_dynamic[slots["fast"]]
    assert not gt.instance_dynamic[slots["parked"]]
    # no freezing of slow vehicles: the 0.4 m/s car still has its (small) flow
    slow = gt.instance[1] == slots["slow"]
    np.testing.assert_allclose(gt.flow[0, 1][slow], 0.4 * DT / 0.25, atol=1e-4)


def test_two_wheelers_are_off_by_default() -> None:
    boxes = [
        [
            ToyBox(
                instance="bike",
                x_m=12.0,
                y_m=20.0,
                length_m=1.8,
                width_m=0.6,
                category="vehicle.bicycle",
            )
        ]
    ] * 7
    keyframes = toy_scene("s", _static_ego(7), boxes).keyframes
    assert window_ground_truth(keyframes, OUTPUT_GRID, GroundTruthConfig()).vehicle.sum() == 0
    on = window_ground_truth(keyframes, OUTPUT_GRID, GroundTruthConfig(include_two_wheelers=True))
    assert on.vehicle[0].sum() == pytest.approx(1.8 * 0.6 / 0.0625, rel=0.1)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"flow_mode": "optical"}, "flow_mode"),
        ({"supersample": 0}, "supersample"),
        ({"dynamic_speed_mps": -1.0}, "dynamic_speed_mps"),
        ({"positive_coverage": 0.0}, "positive_coverage"),
    ],
)
def test_config_errors_name_the_parameter(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GroundTruthConfig(**kwargs)


def test_config_round_trip() -> None:
    cfg = GroundTruthConfig(include_two_wheelers=True, flow_mode="rigid", extra_categories=("x",))
    assert GroundTruthConfig.from_dict(cfg.to_dict()) == cfg
