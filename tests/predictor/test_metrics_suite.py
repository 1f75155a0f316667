"""MetricSuite: per-step and mean metrics of a run, modes, merge, and the markdown tables."""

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
    iou,
    json_safe,
    pr_auc,
    results_markdown,
    soft_iou,
)
from predictor.warp import backward_warp_numpy, flow_cells_to_normalised
from tests.fixtures.metrics import noisy_predictions

P, H, W = 4, 32, 32


def _windows(batch: int = 2, seed: int = 0) -> dict[str, np.ndarray]:
    """GT of ``batch`` windows: car 1 (dynamic) moves +2 columns per keyframe, car 2 is parked."""
    rng = np.random.default_rng(seed)
    instance = np.zeros((batch, P + 1, H, W), dtype=np.int64)
    flow = np.zeros((batch, P, 2, H, W), dtype=np.float32)
    for b in range(batch):
        row = int(rng.integers(2, 10))
        col = int(rng.integers(0, 6))
        for k in range(P + 1):
            instance[b, k, row : row + 4, col + 2 * k : col + 2 * k + 5] = 1
            instance[b, k, 20:25, 20:24] = 2
        for k in range(P):
            # Backward flow of t+k+1 on car 1: position at t+k minus position at t+k+1.
            flow[b, k, 0][instance[b, k + 1] == 1] = -2.0
    return {
        "target_vehicle": (instance > 0).astype(np.float32),
        "target_flow_cells": flow,
        "flow_valid": instance[:, 1:] > 0,
        "instance": instance,
        "instance_dynamic": np.tile(np.array([False, True, False]), (batch, 1)),
    }


def _perfect(gt: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {
        "pred_present": gt["target_vehicle"][:, 0],
        "pred_semantic": gt["target_vehicle"][:, 1:],
        "pred_warped": gt["target_vehicle"][:, 1:],
        "pred_flow_cells": gt["target_flow_cells"],
    }


def _noisy(gt: dict[str, np.ndarray], seed: int) -> dict[str, np.ndarray]:
    return noisy_predictions(gt, seed, keep=0.7, noise=0.4)


def test_perfect_prediction_scores_perfectly() -> None:
    gt = _windows()
    suite = MetricSuite()
    suite.update(**gt, **_perfect(gt))
    r = suite.compute()
    assert r["num_windows"] == 2
    for kind in ("semantic", "warped"):
        for key in ("t+1", "t+4"):
            step = r[kind]["steps"][key]
            assert step["iou"] == 1.0
            assert step["pr_auc"] == pytest.approx(1.0)
            assert step["soft_iou"] == 1.0
        assert r[kind]["mean"]["iou"] == 1.0
        assert r["retention"][kind]["dynamic"]["percent"] == 100.0
        assert r["retention"][kind]["static"]["total"] == 2
    assert r["present"]["iou"] == 1.0
    assert r["epe"]["mean"]["epe_cells"] == 0.0
    assert r["epe"]["steps"]["t+1"]["num_moving_cells"] == 2 * 20  # car 1: 4 x 5 cells
    assert r["flow_grounded"]["source"] == "semantic"
    assert r["flow_grounded"]["mean"]["pr_auc"] == pytest.approx(1.0)
    assert r["flow_grounded"]["mean"]["soft_iou"] == pytest.approx(1.0)


def test_steps_match_the_functions_and_mean_is_over_future_steps() -> None:
    gt = _windows(seed=1)
    pred = _noisy(gt, seed=2)
    suite = MetricSuite()
    suite.update(**gt, **pred)
    r = suite.compute()
    target = gt["target_vehicle"]
    for k in range(P):
        step = r["semantic"]["steps"][f"t+{k + 1}"]
        assert step["iou"] == pytest.approx(iou(pred["pred_semantic"][:, k], target[:, k + 1]))
        assert step["pr_auc"] == pytest.approx(
            pr_auc(pred["pred_semantic"][:, k], target[:, k + 1])
        )
        assert step["soft_iou"] == pytest.approx(
            soft_iou(pred["pred_semantic"][:, k], target[:, k + 1])
        )
    mean_iou = np.mean([r["semantic"]["steps"][f"t+{k}"]["iou"] for k in range(1, P + 1)])
    assert r["semantic"]["mean"]["iou"] == pytest.approx(mean_iou)
    assert r["present"]["iou"] == pytest.approx(iou(pred["pred_present"], target[:, 0]))
    # EPE counts are summed over the steps in the mean, values averaged.
    assert r["epe"]["mean"]["num_cells"] == sum(
        r["epe"]["steps"][f"t+{k}"]["num_cells"] for k in range(1, P + 1)
    )


def test_internal_warp_equals_numpy_twin_of_the_origins() -> None:
    """The suite warps GT(t+k-1) by the predicted flow of t+k; the same grids made by the
    numpy twin and passed in give the same flow-grounded numbers."""
    gt = _windows(seed=3)
    pred = _noisy(gt, seed=4)
    a = MetricSuite()
    a.update(**gt, **pred)
    src = gt["target_vehicle"][:, :P].reshape(-1, 1, H, W)
    flow = flow_cells_to_normalised(pred["pred_flow_cells"].reshape(-1, 2, H, W))
    warped = np.clip(backward_warp_numpy(src, flow).reshape(-1, P, H, W), 0, 1)
    b = MetricSuite()
    b.update(**gt, **pred, warped_origin_occupancy=warped)
    fa, fb = a.compute()["flow_grounded"], b.compute()["flow_grounded"]
    for key in ("pr_auc", "soft_iou"):
        assert fa["mean"][key] == pytest.approx(fb["mean"][key], abs=1e-9)
    # Against the GT at t+k-1 itself (flow ignored), the numbers change: the warp matters.
    c = MetricSuite()
    c.update(**gt, **pred, warped_origin_occupancy=gt["target_vehicle"][:, :P])
    assert c.compute()["flow_grounded"]["mean"]["soft_iou"] != pytest.approx(
        fa["mean"]["soft_iou"], abs=1e-3
    )


def test_modes_semantics_only_and_flow_only() -> None:
    gt = _windows()
    perfect = _perfect(gt)
    sem = MetricSuite()
    sem.update(**gt, pred_present=perfect["pred_present"], pred_semantic=perfect["pred_semantic"])
    r = sem.compute()
    assert r["warped"] is None and r["epe"] is None and r["flow_grounded"] is None
    assert set(r["retention"]) == {"semantic"}

    flow_only = MetricSuite()
    flow_only.update(
        **gt,
        pred_present=perfect["pred_present"],
        pred_warped=perfect["pred_warped"],
        pred_flow_cells=perfect["pred_flow_cells"],
    )
    r = flow_only.compute()
    assert r["semantic"] is None
    assert r["flow_grounded"]["source"] == "warped"
    assert set(r["retention"]) == {"warped"}
    md = results_markdown(r)
    assert "| t+1 (0.5 s) | - | 1.000 | - | 1.000 |" in md


def test_merge_equals_single_pass() -> None:
    gt1, gt2 = _windows(seed=5), _windows(seed=6)
    p1, p2 = _noisy(gt1, 7), _noisy(gt2, 8)
    single = MetricSuite()
    single.update(**gt1, **p1)
    single.update(**gt2, **p2)
    left, right = MetricSuite(), MetricSuite()
    left.update(**gt1, **p1)
    right.update(**gt2, **p2)
    merged = left.merge(right).compute()
    expected = single.compute()
    assert json.dumps(merged, sort_keys=True) == json.dumps(expected, sort_keys=True)
    with pytest.raises(MetricInputError, match="different configs"):
        MetricSuite().merge(MetricSuite(MetricSuiteConfig(two_wheelers_as_vehicles=True)))


def test_results_are_json_and_markdown_tables() -> None:
    gt = _windows()
    suite = MetricSuite()
    suite.update(**gt, **_perfect(gt))
    r = json.loads(json.dumps(suite.compute()))
    md = results_markdown(r, title="tiny")
    assert md.startswith("### tiny")
    assert "Two-wheelers counted as vehicles: no" in md
    assert "| Horizon | IoU Sem | IoU Warped | AUC Sem | AUC Warped |" in md
    assert "| t+4 (2.0 s) | 1.000 | 1.000 | 1.000 | 1.000 |" in md
    assert "| Mean t+1..t+4 | 1.000 | 1.000 | 1.000 | 1.000 |" in md
    assert "| Present t | 1.000 | - | 1.000 | - |" in md
    assert "| Semantic | 100.0 | 2 / 2 | 100.0 | 2 / 2 |" in md
    assert "EPE (m)" in md and "Flow-grounded AUC" in md
    assert "Two-wheelers counted as vehicles: yes" in results_markdown(
        r, two_wheelers_as_vehicles=True
    )
    del r["settings"]["two_wheelers_as_vehicles"]
    with pytest.raises(ValueError, match="two_wheelers_as_vehicles"):
        results_markdown(r)


def test_comparison_table() -> None:
    gt = _windows()
    perfect = MetricSuite()
    perfect.update(**gt, **_perfect(gt))
    copy_present = MetricSuite(MetricSuiteConfig(two_wheelers_as_vehicles=True))
    present = gt["target_vehicle"][:, :1]
    copy_present.update(**gt, pred_semantic=np.repeat(present, P, axis=1))
    md = comparison_markdown({"ours": perfect.compute(), "copy present": copy_present.compute()})
    assert "| Run | Two-wheelers | IoU Sem | IoU Warped | AUC Sem | AUC Warped |" in md
    assert "| ours | no | 1.000 | 1.000 | 1.000 | 1.000 |" in md
    row = next(line for line in md.splitlines() if line.startswith("| copy present | yes"))
    assert float(row.split("|")[3]) < 1.0
    assert "| copy present (semantic) | yes | 0.0 | 0 / 2 | 100.0 | 2 / 2 |" in md


def test_bad_inputs() -> None:
    gt = _windows()
    with pytest.raises(MetricInputError, match="target_vehicle must be"):
        MetricSuite().update(target_vehicle=gt["target_vehicle"][:, :3])
    with pytest.raises(MetricInputError, match="pred_semantic must be"):
        MetricSuite().update(
            target_vehicle=gt["target_vehicle"], pred_semantic=gt["target_vehicle"]
        )
    with pytest.raises(MetricInputError, match="pred_flow_cells must be"):
        MetricSuite().update(
            target_vehicle=gt["target_vehicle"],
            pred_semantic=gt["target_vehicle"][:, 1:],
            pred_flow_cells=gt["target_flow_cells"][:, :, :1],
        )
    with pytest.raises(ValueError, match="num_future_steps"):
        MetricSuiteConfig(num_future_steps=0)
    with pytest.raises(ValueError, match="retention_prob_threshold"):
        MetricSuiteConfig(retention_prob_threshold=1.0)


def test_empty_suite_computes() -> None:
    r = MetricSuite().compute()
    assert r["num_windows"] == 0 and r["semantic"] is None and r["retention"] is None
    assert not math.isnan(float(r["settings"]["resolution_m"]))


def test_json_safe_and_table_columns() -> None:
    gt = _windows()
    suite = MetricSuite()
    suite.update(**gt, pred_semantic=gt["target_vehicle"][:, 1:] * 0.0)  # nothing predicted
    r = suite.compute()
    assert r["retention"]["semantic"]["static"]["percent"] == 0.0
    assert r["semantic"]["steps"]["t+1"]["iou"] == 0.0
    r["semantic"]["steps"]["t+1"]["iou"] = float("nan")
    safe = json_safe(r)
    assert safe["semantic"]["steps"]["t+1"]["iou"] is None
    json.loads(json.dumps(safe, allow_nan=False))
    md = comparison_markdown(
        {"a": r, "b": r}, columns={"Velocity": ["", "yes"], "Output": ["Sem", "Sem"]}
    )
    assert "| Run | Velocity | Output | IoU Sem |" in md
    assert "| b | yes | Sem | 0.000 |" in md
    with pytest.raises(ValueError, match="one per run"):
        comparison_markdown({"a": r}, columns={"Velocity": ["", "yes"]})
