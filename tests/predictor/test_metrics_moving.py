"""Moving-vehicle metrics of MetricSuite (``results["moving"]``) on hand-made grids."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from predictor.metrics import (
    MetricInputError,
    MetricSuite,
    MetricSuiteConfig,
    comparison_markdown,
    results_markdown,
)
from tests.fixtures.metrics import noisy_predictions

P, N = 2, 16
CONFIG = MetricSuiteConfig(num_future_steps=P)
#: Scored cells at every step: the grid minus the parked car's 3 x 3 cells.
SCORED = N * N - 9


def _scene(batch: int = 1) -> dict[str, np.ndarray]:
    """Car 1 (dynamic): rows 2-3, columns 2 + 2s .. 4 + 2s at step s of t..t+2 (6 cells);
    car 2 (parked): rows 10-12, columns 10-12 (9 cells). Backward flow of car 1: -2 columns."""
    instance = np.zeros((batch, P + 1, N, N), dtype=np.int64)
    for s in range(P + 1):
        instance[:, s, 2:4, 2 + 2 * s : 5 + 2 * s] = 1
        instance[:, s, 10:13, 10:13] = 2
    flow = np.zeros((batch, P, 2, N, N), dtype=np.float32)
    flow[:, :, 0][instance[:, 1:] == 1] = -2.0
    return {
        "target_vehicle": (instance > 0).astype(np.float32),
        "target_flow_cells": flow,
        "flow_valid": instance[:, 1:] > 0,
        "instance": instance,
        "instance_dynamic": np.tile(np.array([False, True, False]), (batch, 1)),
    }


def _copy_present(gt: dict[str, np.ndarray], parked: bool = True) -> np.ndarray:
    """(B, P, H, W): the GT at t at every future step, with or without the parked car."""
    present = gt["target_vehicle"][:, :1].copy()
    if not parked:
        present[gt["instance"][:, :1] == 2] = 0.0
    return np.repeat(present, P, axis=1)


def _keras_increment(tp0: float, p0: float, tp1: float, p1: float, pos: float) -> float:
    """One Davis-Goadrich increment between thresholds with (TP, TP + FP) = (tp0, p0) and
    (tp1, p1), ``pos`` positives (CONVENTIONS.md §6)."""
    d_tp, d_p = tp0 - tp1, p0 - p1
    slope = d_tp / d_p
    intercept = tp1 - slope * p1
    log_term = math.log(p0 / p1) if p0 > 0 and p1 > 0 else 0.0
    return slope * (d_tp + intercept * log_term) / pos


@pytest.mark.parametrize("parked", [True, False])
def test_copy_present_moving_iou_by_hand_and_parked_car_changes_nothing(parked: bool) -> None:
    gt = _scene()
    suite = MetricSuite(CONFIG)
    suite.update(
        **gt, pred_present=gt["target_vehicle"][:, 0], pred_semantic=_copy_present(gt, parked)
    )
    r = suite.compute()
    moving = r["moving"]
    # t+1: the copy (columns 2-4) overlaps car 1 (columns 4-6) on column 4: 2 TP, 4 FP, 4 FN.
    # t+2: car 1 at columns 6-8, no overlap: 0 TP, 6 FP, 6 FN.
    steps = moving["semantic"]["steps"]
    assert steps["t+1"]["iou"] == pytest.approx(2 / 10, abs=1e-12)
    assert steps["t+2"]["iou"] == 0.0
    assert moving["semantic"]["mean"]["iou"] == pytest.approx(0.1, abs=1e-12)
    # Binary predictions: TP + FP is every scored cell at the -eps threshold, the copy's 6
    # cells at the inner ones, 0 at 1 + eps; only the first and last segments add area.
    auc_1 = _keras_increment(6, SCORED, 2, 6, 6) + _keras_increment(2, 6, 0, 0, 6)
    auc_2 = _keras_increment(6, SCORED, 0, 6, 6)
    assert steps["t+1"]["pr_auc"] == pytest.approx(auc_1, abs=1e-9)
    assert steps["t+2"]["pr_auc"] == pytest.approx(auc_2, abs=1e-9)
    assert steps["t+1"]["soft_iou"] == pytest.approx(2 / 10, abs=1e-12)  # binary grids
    assert moving["present"]["iou"] == 1.0
    assert moving["num_dynamic_cells"] == 2 * 6
    assert moving["warped"] is None and moving["epe"] is None
    # The all-vehicle IoU at t+1 does see the parked car: (2 + 9) / (10 + 9) or 2 / (10 + 9).
    expected_all = 11 / 19 if parked else 2 / 19
    assert r["semantic"]["steps"]["t+1"]["iou"] == pytest.approx(expected_all, abs=1e-12)


def test_false_positives_off_the_cars_count_and_on_the_parked_car_do_not() -> None:
    gt = _scene()
    pred = gt["target_vehicle"][:, 1:].copy()  # perfect
    pred[:, :, 14, 0:3] = 1.0  # 3 false positives on the road at each step
    pred[:, :, 10:13, 10:13] = 0.0  # the parked car missed: not scored
    suite = MetricSuite(CONFIG)
    suite.update(**gt, pred_semantic=pred)
    steps = suite.compute()["moving"]["semantic"]["steps"]
    for key in ("t+1", "t+2"):
        assert steps[key]["iou"] == pytest.approx(6 / 9, abs=1e-12), key


def test_perfect_prediction_scores_one_on_moving_vehicles() -> None:
    gt = _scene(batch=2)
    suite = MetricSuite(CONFIG)
    target = gt["target_vehicle"]
    suite.update(
        **gt,
        pred_present=target[:, 0],
        pred_semantic=target[:, 1:],
        pred_warped=target[:, 1:],
        pred_flow_cells=gt["target_flow_cells"],
    )
    moving = suite.compute()["moving"]
    assert moving["present"]["iou"] == 1.0
    assert moving["present"]["pr_auc"] == pytest.approx(1.0, abs=1e-9)
    for kind in ("semantic", "warped"):
        for key in ("t+1", "t+2"):
            step = moving[kind]["steps"][key]
            assert step["iou"] == 1.0, (kind, key)
            assert step["pr_auc"] == pytest.approx(1.0, abs=1e-9), (kind, key)
            assert step["soft_iou"] == 1.0, (kind, key)
        assert moving[kind]["mean"]["iou"] == 1.0
    assert moving["epe"]["mean"]["epe_cells"] == 0.0
    assert moving["epe"]["steps"]["t+1"]["num_cells"] == 2 * 6  # car 1 only, both windows
    assert moving["num_dynamic_cells"] == 2 * 2 * 6


def test_no_dynamic_instance_gives_nan_iou_and_zero_auc() -> None:
    gt = _scene()
    gt["instance_dynamic"] = np.zeros_like(gt["instance_dynamic"])
    target = gt["target_vehicle"]
    suite = MetricSuite(CONFIG)
    suite.update(**gt, pred_present=target[:, 0], pred_semantic=target[:, 1:])
    moving = suite.compute()["moving"]
    for step in (moving["present"], moving["semantic"]["steps"]["t+1"]):
        # Every predicted positive lies on a static car: nothing scored is positive.
        assert math.isnan(step["iou"])
        assert step["pr_auc"] == 0.0  # no positives (CONVENTIONS.md §6)
        assert step["soft_iou"] == 0.0  # Waymo: empty ground truth scores 0
    assert math.isnan(moving["semantic"]["mean"]["iou"])
    assert moving["num_dynamic_cells"] == 0
    # The all-vehicle numbers are unaffected by the dynamic flags.
    assert suite.compute()["semantic"]["mean"]["iou"] == 1.0
    # A prediction off the cars, with nothing moving, is a plain 0.
    pred = target[:, 1:].copy()
    pred[:, :, 14, 0] = 1.0
    fp = MetricSuite(CONFIG)
    fp.update(**gt, pred_semantic=pred)
    assert fp.compute()["moving"]["semantic"]["steps"]["t+1"]["iou"] == 0.0


def test_moving_epe_counts_only_dynamic_instances_valid_cells() -> None:
    gt = _scene()
    target_flow = gt["target_flow_cells"]
    flow_valid = gt["flow_valid"].copy()
    car1 = gt["instance"][:, 1:] == 1
    car2 = gt["instance"][:, 1:] == 2
    # Car 1's leftmost column has no valid GT flow (it is predicted 50 cells wrong there).
    for k in range(P):
        flow_valid[:, k, 2:4, 4 + 2 * k] = False
    pred_flow = np.full_like(target_flow, 7.0)  # background: invalid, never counted
    for c in range(2):
        pred_flow[:, :, c][car1] = target_flow[:, :, c][car1] + (1.0 if c == 0 else 0.0)
    pred_flow[:, :, 0][car1 & ~flow_valid] = 50.0
    pred_flow[:, :, 0][car2] = 3.0  # EPE 5 on the parked car
    pred_flow[:, :, 1][car2] = 4.0
    suite = MetricSuite(CONFIG)
    suite.update(
        **{**gt, "flow_valid": flow_valid},
        pred_warped=gt["target_vehicle"][:, 1:],
        pred_flow_cells=pred_flow,
    )
    r = suite.compute()
    moving_epe = r["moving"]["epe"]
    for key in ("t+1", "t+2"):
        assert moving_epe["steps"][key]["epe_cells"] == pytest.approx(1.0), key
        assert moving_epe["steps"][key]["num_cells"] == 4, key  # 6 cells, 2 invalid
    assert moving_epe["mean"]["epe_m"] == pytest.approx(CONFIG.resolution_m)
    assert moving_epe["mean"]["num_cells"] == 2 * 4
    # The all-vehicle EPE also counts the parked car: (4 x 1 + 9 x 5) / 13.
    assert r["epe"]["steps"]["t+1"]["epe_cells"] == pytest.approx(49 / 13)


def _noisy(gt: dict[str, np.ndarray], seed: int) -> dict[str, np.ndarray]:
    return noisy_predictions(gt, seed, keep=0.4, noise=0.6)


def test_merge_equals_one_suite_fed_both_batches() -> None:
    gt1 = _scene(batch=2)
    gt2 = _scene(batch=1)
    gt2["instance"][:, :, 2:4] = np.where(gt2["instance"][:, :, 2:4] == 1, 3, 0)  # another id
    gt2["instance_dynamic"] = np.array([[False, False, False, True]])
    p1, p2 = _noisy(gt1, 1), _noisy(gt2, 2)
    single = MetricSuite(CONFIG)
    single.update(**gt1, **p1)
    single.update(**gt2, **p2)
    left, right = MetricSuite(CONFIG), MetricSuite(CONFIG)
    left.update(**gt1, **p1)
    right.update(**gt2, **p2)
    merged = left.merge(right).compute()
    expected = single.compute()
    assert expected["moving"]["num_dynamic_cells"] == 3 * 2 * 6
    assert 0.0 < expected["moving"]["semantic"]["mean"]["pr_auc"] < 1.0
    assert json.dumps(merged["moving"], sort_keys=True) == json.dumps(
        expected["moving"], sort_keys=True
    )
    # Batch means differ from the streaming numbers: two batches were really merged.
    step = merged["moving"]["warped"]["steps"]["t+1"]
    assert step["pr_auc_batch_mean"] != pytest.approx(step["pr_auc"], abs=1e-6)


def test_absent_without_instances_and_bad_instances_raise() -> None:
    gt = _scene()
    target = gt["target_vehicle"]
    plain = MetricSuite(CONFIG)
    plain.update(target_vehicle=target, pred_semantic=target[:, 1:])
    assert plain.compute()["moving"] is None
    assert MetricSuite(CONFIG).compute()["moving"] is None
    cases = [
        ({"instance_dynamic": np.array([[False, True]])}, "no entry in instance_dynamic"),
        ({"instance_dynamic": np.array([[0, 1, 0]])}, "instance_dynamic must be"),
        ({"instance_dynamic": np.zeros((2, 3), dtype=bool)}, "instance_dynamic must be"),
        ({"instance": gt["instance"][:, :P]}, "instance must be"),
        ({"instance": gt["instance"].astype(np.float32)}, "integer ids"),
        ({"instance": -gt["instance"]}, ">= 0"),
    ]
    for change, match in cases:
        with pytest.raises(MetricInputError, match=match):
            MetricSuite(CONFIG).update(**{**gt, **change}, pred_semantic=target[:, 1:])


def test_moving_tables() -> None:
    gt = _scene()
    copy_present = MetricSuite(CONFIG)
    copy_present.update(
        **gt, pred_present=gt["target_vehicle"][:, 0], pred_semantic=_copy_present(gt)
    )
    r = json.loads(json.dumps(copy_present.compute()))
    md = results_markdown(r)
    assert (
        "Moving vehicles (instances dynamic in the window; parked vehicles' cells not scored)"
        " · dynamic-vehicle cells over t+1..t+2: 12" in md
    )
    assert (
        "| Horizon | IoU Sem | IoU Warped | AUC Sem | AUC Warped | EPE moving-instances (m) |" in md
    )
    auc_1 = r["moving"]["semantic"]["steps"]["t+1"]["pr_auc"]
    assert f"| t+1 (0.5 s) | 0.200 | - | {auc_1:.3f} | - | - |" in md
    assert "| Mean t+1..t+2 | 0.100 | - |" in md
    assert "| Present t | 1.000 | - | 1.000 | - | - |" in md

    without = dict(r, moving=None)
    assert "Moving vehicles" not in results_markdown(without)
    md = comparison_markdown({"copy present": r, "old results": without})
    assert (
        "| Run | IoU Sem moving | IoU Warped moving | AUC Sem moving | AUC Warped moving "
        "| EPE moving-instances (m) |" in md
    )
    mean_auc = r["moving"]["semantic"]["mean"]["pr_auc"]
    assert f"| copy present | 0.100 | - | {mean_auc:.3f} | - | - |" in md
    assert "| old results | - | - | - | - | - |" in md
    assert "Moving vehicles" not in comparison_markdown({"old results": without})
