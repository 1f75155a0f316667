"""The breakdown of eval-filter's errors (evaluation/breakdown.py) and the pictures of the
worst keyframes (evaluation/pictures.py), on hand-made frames."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dogm_pipeline.evaluation import EvalCounts
from dogm_pipeline.evaluation.breakdown import (
    MISSED_CAUSES,
    PREVIOUS_STATES,
    STATIC_RANGE_BANDS,
    Breakdown,
    band_labels,
    band_of,
    missed_cause,
    mover_previous_state,
    previous_state_masks,
)
from dogm_pipeline.evaluation.frame import FrameContext, TruthObject, score_frame
from dogm_pipeline.evaluation.pictures import KeyframePictures
from dogm_pipeline.filter import DogmFrame
from dogm_pipeline.filter.perfect_sensor import box_mask
from dogm_pipeline.geometry import FlatPose, GridSpec

GRID = GridSpec(size_cells=200, resolution_m=0.2)  # 40 m x 40 m


def _frame(t_us: int, center_x: float, states: dict[str, np.ndarray]) -> DogmFrame:
    """A frame centred at (center_x, 0): free everywhere, then the given (H, W) masks set to
    a state (static / dynamic / unknown)."""
    st = np.zeros((4, 200, 200), np.float32)
    st[0] = 1.0
    for name, mask in states.items():
        st[:, mask] = 0.0
        st[{"static": 1, "dynamic": 2, "unknown": 3}[name], mask] = 1.0
    return DogmFrame(
        timestamp_us=t_us, sample_token=f"s{t_us}", grid=GRID,
        grid_pose=FlatPose(x_m=center_x, y_m=0.0, yaw_rad=0.0), states=st,
        velocity=np.zeros((2, 200, 200), np.float32),
        velocity_cov=np.zeros((3, 200, 200), np.float32),
        velocity_valid=np.ones((200, 200), bool),
    )  # fmt: skip


def _boxes(center_x: float, *boxes: tuple[float, float, float, float]) -> np.ndarray:
    return box_mask(
        GRID, (center_x, 0.0), np.array([[x, y, 0.0, ln, wd] for x, y, ln, wd in boxes])
    )


def test_band_labels_and_bands():
    assert band_labels((5.0, 10.0), "m") == ("0-5 m", "5-10 m", "10+ m")
    labels = band_labels((5.0, 10.0), "m")
    assert [band_of(v, (5.0, 10.0), labels) for v in (0.0, 4.99, 5.0, 9.9, 10.0, 99.0)] == [
        "0-5 m", "0-5 m", "5-10 m", "5-10 m", "10+ m", "10+ m",
    ]  # fmt: skip


def test_previous_state_follows_the_world_place_across_a_grid_shift():
    wall = _boxes(0.0, (6.0, 0.0, 1.0, 4.0))
    prev = _frame(0, 0.0, {"unknown": _boxes(0.0, (10.0, 0.0, 2.0, 2.0)), "static": wall})
    # the grid moved 2 m along +x: the same world places are 10 cells further up (rows -x)
    cur = _frame(500_000, 2.0, {})
    masks = previous_state_masks(cur, prev)
    assert set(masks) == set(PREVIOUS_STATES)
    # exclusive and complete
    total = sum(m.astype(int) for m in masks.values())
    assert (total == 1).all()
    np.testing.assert_array_equal(masks["unknown"], _boxes(2.0, (10.0, 0.0, 2.0, 2.0)))
    np.testing.assert_array_equal(masks["occupied"], _boxes(2.0, (6.0, 0.0, 1.0, 4.0)))
    assert masks["new_to_grid"][:10].all() and not masks["new_to_grid"][10:].any()
    first = previous_state_masks(cur, None)
    assert first["first_keyframe"].all() and not first["unknown"].any()


def test_static_breakdown_counts_range_previous_state_and_situations():
    near_wall = (3.0, 0.0, 1.0, 2.0)  # 3 m ahead: 0-5 m band
    far_wall = (15.0, 0.0, 1.0, 2.0)  # 10-20 m band
    prev = _frame(0, 0.0, {"static": _boxes(0.0, near_wall), "unknown": _boxes(0.0, far_wall)})
    cur_masks = {"static": _boxes(0.0, near_wall), "dynamic": _boxes(0.0, far_wall)}
    cur = _frame(500_000, 0.0, cur_masks)
    occupied = cur_masks["static"] | cur_masks["dynamic"]
    near_objects = _boxes(0.0, (15.0, 0.0, 5.0, 5.0))
    measured = cur_masks["dynamic"]  # the near wall is only remembered
    b = Breakdown()
    b.add_static(cur, occupied, prev, near_objects, measured)
    rep = b.report()
    n_near, n_far = int(cur_masks["static"].sum()), int(cur_masks["dynamic"].sum())
    by_range = rep["static_false_dynamic_by_range"]
    assert by_range["0-5 m"] == {"total": n_near, "dynamic": 0, "rate": 0.0, "share": 0.0}
    assert by_range["10-20 m"]["total"] == n_far and by_range["10-20 m"]["rate"] == 1.0
    assert math.isnan(by_range["40+ m"]["rate"])
    prev_state = rep["static_false_dynamic_by_previous_state"]
    assert prev_state["unknown"]["dynamic"] == n_far and prev_state["unknown"]["share"] == 1.0
    assert prev_state["occupied"] == {"total": n_near, "dynamic": 0, "rate": 0.0, "share": 0.0}
    situation = rep["static_false_dynamic_by_situation"]
    assert situation["close_to_ego_5m"]["total"] == n_near
    assert situation["near_object_2m"]["dynamic"] == n_far
    assert situation["not_measured"]["total"] == n_near
    assert situation["grid_edge_2m"]["total"] == 0


def test_missed_movers_by_band_and_first_cause():
    assert [missed_cause(*a) for a in [
        (0.2, 5.0, 8.0, 10.0), (1.0, 1.0, 8.0, 10.0), (1.0, 5.0, 1.0, 10.0),
        (1.0, 5.0, 8.0, 35.0), (1.0, 5.0, 8.0, 10.0), (1.0, math.nan, 8.0, 10.0),
    ]] == ["little_support", "first_seconds", "slow", "far", "other", "other"]  # fmt: skip
    b = Breakdown()
    b.add_mover(
        detected=True, range_m=12.0, speed_mps=6.0, area_m2=3.0, in_view_s=4.0,
        previous_state="free",
    )  # fmt: skip
    b.add_mover(
        detected=False, range_m=25.0, speed_mps=1.0, area_m2=1.0, in_view_s=4.0,
        previous_state="unknown",
    )  # fmt: skip
    rep = b.report()
    by_previous = rep["moving_missed_by_previous_state"]
    assert set(by_previous) == set(PREVIOUS_STATES)
    assert by_previous["free"] == {"total": 1, "missed": 0, "rate": 0.0, "share": 0.0}
    assert by_previous["unknown"] == {"total": 1, "missed": 1, "rate": 1.0, "share": 1.0}
    assert rep["moving_missed_by_range"]["10-20 m"] == {
        "total": 1, "missed": 0, "rate": 0.0, "share": 0.0,
    }  # fmt: skip
    assert rep["moving_missed_by_range"]["20-30 m"]["share"] == 1.0
    assert rep["moving_missed_by_speed"]["0-2 m/s"]["missed"] == 1
    assert rep["moving_missed_by_support"]["0.5-2 m2"]["missed"] == 1
    assert rep["moving_missed_by_cause"] == {c: int(c == "slow") for c in MISSED_CAUSES}


def test_score_frame_fills_the_breakdown_and_offers_the_worst_frames(tmp_path):
    mover = TruthObject(
        box=np.array([10.0, 0.0, 0.0, 4.0, 2.0]), velocity=np.array([5.0, 0.0]), kind="moving",
        key="m", in_view_s=3.0,
    )  # fmt: skip
    wall = (0.0, -8.0, 10.0, 0.6)
    counts = EvalCounts()
    pictures = KeyframePictures(1)
    prev = None
    car = _boxes(0.0, (10.0, 0.0, 4.0, 2.0))  # the mover, static: missed every time
    for i, dyn_wall in enumerate((False, True, False)):
        masks = (
            {"static": car, "dynamic": _boxes(0.0, wall)}
            if dyn_wall
            else {"static": car | _boxes(0.0, wall)}
        )
        fr = _frame(i * 500_000, 0.0, masks)
        score_frame(
            fr, [mover], None, counts, 0.0, truth_free=False, static_outside_m=1.0,
            context=FrameContext(previous=prev, scene="s"), pictures=pictures,
        )  # fmt: skip
        prev = fr
    rep = counts.report()
    n_wall = int(_boxes(0.0, wall).sum())
    assert rep["static_cells"] == 3 * n_wall
    assert rep["static_false_dynamic_rate"] == pytest.approx(1 / 3)
    assert rep["static_false_dynamic_by_range"]["5-10 m"]["dynamic"] == n_wall
    assert rep["moving_missed_by_cause"]["other"] == 3
    # the first keyframe has no previous state; then the car stands in its own old cells
    by_previous = rep["moving_missed_by_previous_state"]
    assert by_previous["first_keyframe"]["missed"] == 1 and by_previous["occupied"]["missed"] == 2
    assert set(rep["static_false_dynamic_by_range"]) == set(STATIC_RANGE_BANDS)
    paths = pictures.write(tmp_path / "pics")
    assert len(paths) == 1 and paths[0].is_file() and paths[0].stat().st_size > 1000
    summary = json.loads((tmp_path / "pics" / "worst_keyframes.json").read_text())
    # the worst keyframe: the one with the false-dynamic wall (and its missed mover)
    assert summary == [
        {
            "png": paths[0].name, "scene": "s", "timestamp_us": 500_000,
            "false_dynamic_static_cells": n_wall, "missed_movers": 1,
        }
    ]  # fmt: skip


def test_a_mover_is_counted_under_what_most_of_its_footprint_moved_into():
    shape = (4, 4)
    free = np.zeros(shape, bool)
    free[:, :2] = True
    unknown = ~free
    masks = {st: np.zeros(shape, bool) for st in PREVIOUS_STATES}
    masks["free"], masks["unknown"] = free, unknown
    footprint = np.zeros(shape, bool)
    footprint[0, 1:4] = True  # one cell in believed-free space, two in unseen space
    assert mover_previous_state(footprint, masks) == "unknown"
    footprint[1, 0:2] = True  # now three and two
    assert mover_previous_state(footprint, masks) == "free"
    footprint[0, 3] = False
    footprint[1, 3] = True
    footprint[1, 1] = False  # two and two: the tie goes to the earlier state, "unknown"
    assert mover_previous_state(footprint, masks) == "unknown"
