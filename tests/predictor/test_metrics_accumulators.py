"""Streaming accumulators: split sums, per-batch means, merge, EPE and flow-grounded AUC."""

from __future__ import annotations

import math
import pickle
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from predictor.metrics import (
    EPEAccumulator,
    FlowGroundedAccumulator,
    IoUAccumulator,
    MetricInputError,
    PRAUCAccumulator,
    SoftIoUAccumulator,
    flow_grounded_occupancy,
    iou,
    pr_auc,
    soft_iou,
)


def _batches(seed: int, count: int = 3, shape=(2, 16, 16)):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        target = (rng.random(shape) < 0.2).astype(np.float32)
        pred = np.clip(0.6 * target + 0.5 * rng.random(shape), 0, 1).astype(np.float32)
        out.append((pred, target))
    return out


def test_streaming_equals_one_pass_over_concatenation() -> None:
    batches = _batches(0)
    pred = np.concatenate([p for p, _ in batches])
    target = np.concatenate([t for _, t in batches])
    acc_iou, acc_auc, acc_soft = IoUAccumulator(), PRAUCAccumulator(), SoftIoUAccumulator()
    for p, t in batches:
        acc_iou.update(p, t)
        acc_auc.update(p, t)
        acc_soft.update(p, t)
    assert acc_iou.compute() == pytest.approx(iou(pred, target), abs=1e-12)
    assert acc_auc.compute() == pytest.approx(pr_auc(pred, target), abs=1e-12)
    assert acc_soft.compute() == pytest.approx(soft_iou(pred, target), abs=1e-12)
    # Waymo's per-batch mean is a different number: the mean of the per-batch values.
    assert acc_auc.compute_batch_mean() == pytest.approx(
        np.mean([pr_auc(p, t) for p, t in batches]), abs=1e-12
    )
    assert acc_soft.compute_batch_mean() == pytest.approx(
        np.mean([soft_iou(p, t) for p, t in batches]), abs=1e-12
    )


def test_batch_mean_differs_from_streaming_on_uneven_batches() -> None:
    """One batch with a perfect small positive, one with a poor large one: the per-batch
    mean weights them equally, the streaming value by their cells."""
    good_p, good_t = np.array([1.0, 0.0]), np.array([1.0, 0.0])
    bad_p, bad_t = np.full(100, 0.5), (np.arange(100) < 10).astype(float)
    acc = PRAUCAccumulator()
    acc.update(good_p, good_t)
    acc.update(bad_p, bad_t)
    assert acc.compute_batch_mean() == pytest.approx((1.0 + 0.1) / 2)
    assert acc.compute() != pytest.approx(acc.compute_batch_mean())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), split=st.integers(1, 4))
def test_merge_equals_single_pass(seed: int, split: int) -> None:
    batches = _batches(seed, count=5, shape=(1, 8, 8))

    def fresh() -> list[Any]:
        return [IoUAccumulator(), PRAUCAccumulator(), SoftIoUAccumulator()]

    single, left, right = fresh(), fresh(), fresh()
    for i, (p, t) in enumerate(batches):
        for acc in single:
            acc.update(p, t)
        for acc in left if i < split else right:
            acc.update(p, t)
    for a, b, s in zip(left, right, single, strict=True):
        merged = pickle.loads(pickle.dumps(a)).merge(pickle.loads(pickle.dumps(b)))
        for name in ("compute", "compute_batch_mean"):
            if hasattr(s, name):
                want, got = getattr(s, name)(), getattr(merged, name)()
                assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(
                    want, abs=1e-12
                )


def test_merge_rejects_mismatches() -> None:
    with pytest.raises(MetricInputError, match="threshold"):
        IoUAccumulator(0.5).merge(IoUAccumulator(0.4))
    with pytest.raises(MetricInputError, match="thresholds"):
        PRAUCAccumulator(100).merge(PRAUCAccumulator(50))
    with pytest.raises(MetricInputError, match="cannot merge"):
        IoUAccumulator().merge(SoftIoUAccumulator())  # type: ignore[arg-type]


def test_empty_accumulators() -> None:
    assert math.isnan(IoUAccumulator().compute())
    assert PRAUCAccumulator().compute() == 0.0
    assert math.isnan(PRAUCAccumulator().compute_batch_mean())
    assert SoftIoUAccumulator().compute() == 0.0
    assert math.isnan(EPEAccumulator().compute()["epe_cells"])


# ----------------------------------------------------------------------------- EPE


def test_epe_hand_computed() -> None:
    # One batch, 1 x 3 cells. GT flow: (0, 0), (3, 0), (0, -2). Pred: (3, 4), (3, 1), (0, 0).
    target = np.zeros((1, 2, 1, 3))
    target[0, 0, 0, 1] = 3.0
    target[0, 1, 0, 2] = -2.0
    pred = np.zeros((1, 2, 1, 3))
    pred[0, :, 0, 0] = (3.0, 4.0)
    pred[0, :, 0, 1] = (3.0, 1.0)
    # Errors: 5, 1, 2 cells.
    acc = EPEAccumulator(resolution_m=0.25)
    acc.update(pred, target)
    r = acc.compute()
    assert r["epe_cells"] == pytest.approx(8 / 3)
    assert r["epe_m"] == pytest.approx(8 / 3 * 0.25)
    assert r["epe_moving_cells"] == pytest.approx(3 / 2)  # the zero-flow cell is left out
    assert r["epe_moving_m"] == pytest.approx(3 / 8)
    assert (r["num_cells"], r["num_moving_cells"]) == (3.0, 2.0)

    masked = EPEAccumulator()
    masked.update(pred, target, valid=np.array([[[True, False, True]]]))
    r = masked.compute()
    assert r["epe_cells"] == pytest.approx(7 / 2)
    assert r["epe_moving_cells"] == pytest.approx(2.0)

    other = EPEAccumulator()
    other.update(pred, target)
    merged = masked.merge(other).compute()
    assert merged["epe_cells"] == pytest.approx((7 + 8) / 5)


def test_epe_bad_input() -> None:
    with pytest.raises(MetricInputError, match=r"\(\.\.\., 2, H, W\)"):
        EPEAccumulator().update(np.zeros((1, 3, 4, 4)), np.zeros((1, 3, 4, 4)))
    with pytest.raises(MetricInputError, match="finite"):
        EPEAccumulator().update(np.full((1, 2, 4, 4), np.nan), np.zeros((1, 2, 4, 4)))
    with pytest.raises(MetricInputError, match="valid must have shape"):
        EPEAccumulator().update(
            np.zeros((1, 2, 4, 4)), np.zeros((1, 2, 4, 4)), np.ones((1, 2, 4, 4), bool)
        )


# -------------------------------------------------------------- flow-grounded AUC


def test_flow_grounded_hand_computed_and_order() -> None:
    """Waymo: metrics of O_hat * warp(O_{t+k-1}, F_hat) (prediction) against O_{t+k} (target).

    Cells: the occupancy head says 0.9 on cells 0, 1, 2; the warped origin is 1 on cells 0,
    1 and 0.2 on cell 2 (the flow does not support it); the GT vehicle is on cells 0, 1.
    Grounded = [0.9, 0.9, 0.18, 0, 0, 0]; ranked by it, positives come first: AUC = 1.
    With the arguments swapped (the pre-2022-05 forks) the GT grid becomes the
    "prediction" and every non-zero grounded cell a "positive": a different number.
    """
    pred_occupancy = np.array([0.9, 0.9, 0.9, 0.0, 0.0, 0.0])
    warped_origin = np.array([1.0, 1.0, 0.2, 0.0, 0.0, 0.0])
    target = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    grounded = flow_grounded_occupancy(
        pred_occupancy=pred_occupancy, warped_origin_occupancy=warped_origin
    )
    np.testing.assert_allclose(grounded, [0.9, 0.9, 0.18, 0, 0, 0])
    acc = FlowGroundedAccumulator()
    acc.update(
        pred_occupancy=pred_occupancy,
        warped_origin_occupancy=warped_origin,
        target_occupancy=target,
    )
    r = acc.compute()
    assert r["pr_auc"] == pytest.approx(1.0)
    # soft IoU: sum(p g) = 1.8; sum(p + g - p g) = 1.98 + 2 - 1.8 = 2.18
    assert r["soft_iou"] == pytest.approx(1.8 / 2.18)
    assert r["pr_auc_batch_mean"] == pytest.approx(1.0)

    # What the swapped call computes, with Keras' bool cast of y_true (non-zero = positive):
    # labels [1, 1, 1, 0, 0, 0], scores [1, 1, 0, 0, 0, 0]. TP = 3 / 2 / 0, P = 6 / 2 / 0 on
    # thresholds 0 / 1..98 / 99: i = 1 adds 1/4 * (1 + 3/2 ln 3) / 3, i = 99 adds 2/3.
    swapped = pr_auc(target, (grounded > 0).astype(float))
    assert swapped == pytest.approx(2 / 3 + (1 + 1.5 * math.log(3)) / 12, abs=1e-12)
    assert r["pr_auc"] != pytest.approx(swapped)


def test_flow_grounded_is_keyword_only_and_checked() -> None:
    with pytest.raises(TypeError):
        flow_grounded_occupancy(np.zeros(3), np.zeros(3))  # type: ignore[misc]
    with pytest.raises(MetricInputError, match="warped_origin_occupancy must hold"):
        flow_grounded_occupancy(pred_occupancy=np.zeros(3), warped_origin_occupancy=np.full(3, 2.0))
