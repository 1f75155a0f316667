"""eval-filter scoring on hand-made frames and truth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dogm_pipeline.evaluation import EvalCounts, score_synthetic
from dogm_pipeline.evaluation.frame import (
    FEW_POINTS,
    MIN_LIDAR_POINTS,
    motion_phase,
    speed_rate_mps2,
    vehicle_kind,
)
from dogm_pipeline.filter import DogmFrame
from dogm_pipeline.filter.errors import FilterError
from dogm_pipeline.filter.perfect_sensor import box_mask
from dogm_pipeline.geometry import FlatPose, GridSpec, world_vectors_to_grid_channels

GRID = GridSpec(size_cells=100, resolution_m=0.2)


def _frame(
    t_us: int,
    mover_xy: tuple[float, float],
    mover_dynamic: bool,
    parked_dynamic: bool,
    mover_v: tuple[float, float] = (9.0, 0.0),
) -> DogmFrame:
    center = (0.0, 0.0)
    st = np.zeros((4, 100, 100), np.float32)
    st[0] = 1.0  # free everywhere
    vel = np.zeros((2, 100, 100), np.float32)
    mover = box_mask(GRID, center, np.array([[*mover_xy, 0.0, 4.0, 2.0]]))
    parked = box_mask(GRID, center, np.array([[-5.0, 5.0, 0.0, 4.0, 2.0]]))
    wall = box_mask(GRID, center, np.array([[0.0, -8.0, 0.0, 10.0, 0.6]]))
    for m, dyn in ((mover, mover_dynamic), (parked, parked_dynamic), (wall, False)):
        st[:, m] = 0.0
        st[2 if dyn else 1, m] = 1.0
    vel[:, mover] = world_vectors_to_grid_channels(np.array(mover_v), 0.0)[:, None]
    return DogmFrame(
        timestamp_us=t_us, sample_token=f"s{t_us}", grid=GRID, grid_pose=FlatPose(x_m=0.0, y_m=0.0, yaw_rad=0.0),
        states=st, velocity=vel, velocity_cov=np.zeros((3, 100, 100), np.float32),
        velocity_valid=np.ones((100, 100), bool),
    )  # fmt: skip


def _truth(path, stamps, speeds=None):
    t = len(stamps)
    pose = np.zeros((t, 2, 3))
    pose[:, 0, :2] = [[2.0 + 0.5 * i, 0.0] for i in range(t)]
    pose[:, 1, :2] = [-5.0, 5.0]
    vel = np.zeros((t, 2, 2))
    vel[:, 0] = [10.0, 0.0]
    if speeds is not None:
        vel[:, 0, 0] = speeds
    np.savez(
        path, sweep_timestamps_us=np.array(stamps, np.int64), ego_pose=np.zeros((t, 3)),
        object_instance_token=np.array(["a", "b"]), object_category=np.array(["vehicle.car", "vehicle.car"]),
        object_size_wlh_m=np.array([[2.0, 4.0, 1.5], [2.0, 4.0, 1.5]]), object_pose=pose,
        object_velocity_mps=vel, object_present=np.ones((t, 2), bool), object_parked=np.array([False, True]),
        static_boxes=np.array([[0.0, -8.0, 0.0, 10.0, 0.6, 3.0]]),
    )  # fmt: skip


def test_scores_of_a_perfect_and_a_wrong_filter(tmp_path):
    stamps = [i * 500_000 for i in range(5)]
    _truth(tmp_path / "t.npz", stamps)
    good = [_frame(t, (2.0 + 0.5 * i, 0.0), True, False) for i, t in enumerate(stamps)]
    c = EvalCounts()
    score_synthetic(good, tmp_path / "t.npz", c, margin_m=0.0)
    rep = c.report()
    # keyframes 2..4 are >= 1 s after first in view
    assert rep["moving_vehicle_keyframes"] == 3
    assert rep["dynamic_detection_rate"] == 1.0
    assert math.isclose(rep["velocity_error_median_mps"], 1.0, abs_tol=1e-5)
    assert math.isclose(rep["velocity_error_along_median_mps"], -1.0, abs_tol=1e-5)  # slow
    assert math.isclose(rep["velocity_error_cross_median_mps"], 0.0, abs_tol=1e-5)
    assert math.isclose(rep["object_velocity_error_median_mps"], 1.0, abs_tol=1e-5)
    assert math.isclose(rep["velocity_error_median_steady_mps"], 1.0, abs_tol=1e-5)
    assert math.isnan(rep["velocity_error_median_accelerating_mps"])
    assert math.isnan(rep["velocity_error_median_braking_mps"])
    assert rep["parked_false_dynamic_rate"] == 0.0 and rep["static_false_dynamic_rate"] == 0.0
    assert rep["occupied_agreement"] == 1.0 and rep["free_agreement"] == 1.0
    bad = [_frame(t, (2.0 + 0.5 * i, 0.0), False, True) for i, t in enumerate(stamps)]
    c = EvalCounts()
    score_synthetic(bad, tmp_path / "t.npz", c, margin_m=0.0)
    rep = c.report()
    assert rep["dynamic_detection_rate"] == 0.0 and rep["parked_false_dynamic_rate"] == 1.0


def test_synthetic_vehicles_are_scored_from_the_lidar_points_of_their_keyframe(tmp_path):
    # as on real scenes: a moving vehicle the keyframe's sweep hits with fewer than
    # MIN_LIDAR_POINTS returns is counted apart, not scored (here the filter missed it at
    # those keyframes: remembered, static occupancy); a parked one is not scored either
    stamps = [i * 500_000 for i in range(6)]
    _truth(tmp_path / "t.npz", stamps)
    frames = [_frame(t, (2.0 + 0.5 * i, 0.0), i != 3, i == 4) for i, t in enumerate(stamps)]
    plenty = {t: {"a": 100, "b": 100} for t in stamps}
    c = EvalCounts()
    score_synthetic(frames, tmp_path / "t.npz", c, margin_m=0.0, lidar_points=plenty)
    rep = c.report()
    assert rep["moving_vehicle_keyframes"] == 4 and rep["dynamic_detection_rate"] == 0.75
    assert rep["moving_vehicle_keyframes_few_lidar_points"] == 0
    assert rep["parked_false_dynamic_rate"] > 0
    # keyframe 3: the mover hidden (5 returns); keyframe 4: the parked car not listed (none)
    few = {t: dict(v) for t, v in plenty.items()}
    few[stamps[3]]["a"] = MIN_LIDAR_POINTS - 15
    del few[stamps[4]]["b"]
    c = EvalCounts()
    score_synthetic(frames, tmp_path / "t.npz", c, margin_m=0.0, lidar_points=few)
    rep = c.report()
    assert rep["moving_vehicle_keyframes"] == 3 and rep["dynamic_detection_rate"] == 1.0
    assert rep["moving_vehicle_keyframes_few_lidar_points"] == 1
    assert rep["parked_false_dynamic_rate"] == 0.0
    # without the counts (None) every vehicle counts as hit: the first figures
    c = EvalCounts()
    score_synthetic(frames, tmp_path / "t.npz", c, margin_m=0.0)
    assert c.report()["dynamic_detection_rate"] == 0.75


@pytest.mark.parametrize(
    ("parked", "moving", "points", "kind"),
    [(True, False, 20, "parked"), (True, True, 20, "parked"), (False, True, 20, "moving"),
     (False, False, 20, "other"), (False, True, 19, FEW_POINTS), (True, False, 19, "other"),
     (False, False, 0, "other")],
)  # fmt: skip
def test_vehicle_kind(parked, moving, points, kind):
    assert MIN_LIDAR_POINTS == 20
    assert vehicle_kind(parked, moving, points) == kind


def _without_nan(value):  # type: ignore[no-untyped-def]
    """``value`` with NaN floats as None, recursively (NaN != NaN)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _without_nan(v) for k, v in value.items()}
    return value


def test_frames_scored_from_a_generator_as_from_a_list_and_in_time_order(tmp_path):
    # eval-filter scores frames as the filter yields them (iter_scene), keeping none
    stamps = [i * 500_000 for i in range(5)]
    _truth(tmp_path / "t.npz", stamps)
    frames = [_frame(t, (2.0 + 0.5 * i, 0.0), i % 2 == 0, False) for i, t in enumerate(stamps)]
    listed, streamed = EvalCounts(), EvalCounts()
    score_synthetic(frames, tmp_path / "t.npz", listed, margin_m=0.0)
    score_synthetic((f for f in frames), tmp_path / "t.npz", streamed, margin_m=0.0)
    a, b = listed.report(), streamed.report()
    assert a["moving_vehicle_keyframes"] == 3 and a["dynamic_detection_rate"] == 2 / 3
    assert _without_nan(a) == _without_nan(b)
    with pytest.raises(FilterError, match="time order"):
        score_synthetic(frames[::-1], tmp_path / "t.npz", EvalCounts(), margin_m=0.0)


def test_velocity_error_breakdown_along_across_and_per_object(tmp_path):
    stamps = [i * 500_000 for i in range(5)]
    _truth(tmp_path / "t.npz", stamps)
    # the truth drives at (10, 0): cells at (11, -2) are 1 m/s fast and 2 m/s off sideways
    frames = [
        _frame(t, (2.0 + 0.5 * i, 0.0), True, False, mover_v=(11.0, -2.0))
        for i, t in enumerate(stamps)
    ]
    c = EvalCounts()
    score_synthetic(frames, tmp_path / "t.npz", c, margin_m=0.0)
    rep = c.report()
    assert math.isclose(rep["velocity_error_along_median_mps"], 1.0, abs_tol=1e-5)
    assert math.isclose(rep["velocity_error_cross_median_mps"], 2.0, abs_tol=1e-5)
    assert math.isclose(rep["velocity_error_median_mps"], math.sqrt(5.0), abs_tol=1e-5)
    assert math.isclose(rep["object_velocity_error_median_mps"], math.sqrt(5.0), abs_tol=1e-5)
    assert len(c.object_errors) == 3  # one per scored moving-vehicle keyframe
    # a shear along the footprint (rear 8, front 12 m/s) cancels in the object error only
    sheared = []
    for i, t in enumerate(stamps):
        fr = _frame(t, (2.0 + 0.5 * i, 0.0), True, False, mover_v=(10.0, 0.0))
        m = box_mask(GRID, (0.0, 0.0), np.array([[2.0 + 0.5 * i, 0.0, 0.0, 4.0, 2.0]]))
        rows = np.flatnonzero(m.any(axis=1))
        front = np.zeros_like(m)
        front[rows[: len(rows) // 2]] = True  # rows of smaller index lie at larger world x
        vel = fr.velocity.copy()
        for sel, vx in ((m & front, 12.0), (m & ~front, 8.0)):
            vel[:, sel] = world_vectors_to_grid_channels(np.array([vx, 0.0]), 0.0)[:, None]
        sheared.append(dataclasses.replace(fr, velocity=vel))
    c = EvalCounts()
    score_synthetic(sheared, tmp_path / "t.npz", c, margin_m=0.0)
    rep = c.report()
    assert math.isclose(rep["velocity_error_median_mps"], 2.0, abs_tol=1e-5)
    assert rep["object_velocity_error_median_mps"] < 1e-5


def test_speed_rate_and_motion_phases():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    v = np.array([5.0, 5.0, 6.0, 7.0, 7.0])
    assert math.isclose(speed_rate_mps2(t, v, 1.0), 2.0)  # (7 - 5) / 1 s
    assert math.isclose(speed_rate_mps2(t, v, 0.0), 0.0)  # window clipped to [0, 0.5]
    assert math.isclose(speed_rate_mps2(t, v, 0.25), 0.5 / 0.75)  # [0, 0.75]: 5 -> 5.5
    assert math.isnan(speed_rate_mps2(t[:1], v[:1], 0.0))
    assert motion_phase(2.0) == "accelerating" and motion_phase(-0.6) == "braking"
    assert motion_phase(0.3) == "steady" and motion_phase(float("nan")) is None


def test_velocity_error_by_motion_phase(tmp_path):
    # the truth speeds up at 2 m/s^2 from 2.0 s on; the cells keep 9 m/s
    stamps = [i * 500_000 for i in range(7)]
    speeds = np.array([10.0, 10.0, 10.0, 10.0, 10.0, 11.0, 12.0])
    _truth(tmp_path / "t.npz", stamps, speeds)
    frames = [_frame(t, (2.0 + 0.5 * i, 0.0), True, False) for i, t in enumerate(stamps)]
    c = EvalCounts()
    score_synthetic(frames, tmp_path / "t.npz", c, margin_m=0.0)
    rep = c.report()
    # keyframes 2..6 score: steady at 1.0 and 1.5 s (error 1); accelerating at 2.0 s
    # (1 m/s^2, error 1), 2.5 s (2 m/s^2, error 2) and 3.0 s (window clipped to [2.5, 3]:
    # 2 m/s^2, error 3), with about as many cells each: median 2
    assert math.isclose(rep["velocity_error_median_steady_mps"], 1.0, abs_tol=1e-5)
    assert math.isclose(rep["velocity_error_median_accelerating_mps"], 2.0, abs_tol=1e-5)
    assert math.isnan(rep["velocity_error_median_braking_mps"])
    assert rep["velocity_cells_braking"] == 0
    assert (
        rep["velocity_cells_steady"] + rep["velocity_cells_accelerating"] == rep["velocity_cells"]
    )
    assert 0.3 < rep["velocity_cells_steady"] / rep["velocity_cells"] < 0.5  # 2 of 5 keyframes


def test_velocity_error_by_cell_state_and_the_vehicles_behind_the_rates(tmp_path):
    stamps = [i * 500_000 for i in range(5)]
    _truth(tmp_path / "t.npz", stamps)
    # the mover's front half dynamic at the truth's velocity, its rear half static at rest
    frames, static_cells = [], {}
    for i, t in enumerate(stamps):
        fr = _frame(t, (2.0 + 0.5 * i, 0.0), True, False, mover_v=(10.0, 0.0))
        m = box_mask(GRID, (0.0, 0.0), np.array([[2.0 + 0.5 * i, 0.0, 0.0, 4.0, 2.0]]))
        rear = m.copy()
        rear[np.flatnonzero(m.any(axis=1))[: int(m.any(axis=1).sum()) // 2]] = False
        st, vel = fr.states.copy(), fr.velocity.copy()
        st[2, rear], st[1, rear] = 0.0, 1.0
        vel[:, rear] = 0.0
        static_cells[t] = (int(rear.sum()), int((m & ~rear).sum()))
        frames.append(dataclasses.replace(fr, states=st, velocity=vel))
    c = EvalCounts()
    score_synthetic(frames, tmp_path / "t.npz", c, margin_m=0.0)
    rep = c.report()
    assert math.isclose(rep["velocity_error_median_dynamic_cells_mps"], 0.0, abs_tol=1e-5)
    assert math.isclose(rep["velocity_error_median_static_cells_mps"], 10.0, abs_tol=1e-5)
    assert rep["velocity_cells_dynamic"] + rep["velocity_cells_static"] == rep["velocity_cells"]
    scored = stamps[2:]  # keyframes >= 1 s after the first in view
    assert rep["velocity_cells_static"] == sum(static_cells[t][0] for t in scored)
    assert rep["velocity_cells_dynamic"] == sum(static_cells[t][1] for t in scored)
    # three scored keyframes of one vehicle
    assert rep["moving_vehicles"] == 1 and rep["moving_keyframes_top_vehicle_share"] == 1.0
    assert math.isnan(EvalCounts().report()["velocity_error_median_static_cells_mps"])
