"""IoU, soft IoU and Keras-exact PR-AUC (CONVENTIONS.md §6) on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from predictor.metrics import (
    MetricInputError,
    iou,
    iou_counts,
    pr_auc,
    pr_auc_from_counts,
    pr_counts,
    pr_thresholds,
    soft_iou,
)

# --------------------------------------------------------------------- references


def literal_pr_auc(pred: np.ndarray, target: np.ndarray, num_thresholds: int = 100) -> float:
    """Slow, literal PR-AUC from the text of CONVENTIONS.md §6 (independent of the module).

    Loops over thresholds, counts by comparison, then applies the interpolation increment
    term by term with explicit guards.
    """
    n = num_thresholds
    thresholds = [-1e-7] + [i / (n - 1) for i in range(1, n - 1)] + [1 + 1e-7]
    pred = np.asarray(pred, dtype=np.float64).ravel()
    pos = np.asarray(target).ravel() >= 0.5
    tp, fp, fn = [], [], []
    for thr in thresholds:
        predicted = pred > thr
        tp.append(float(np.sum(predicted & pos)))
        fp.append(float(np.sum(predicted & ~pos)))
        fn.append(float(np.sum(~predicted & pos)))
    total = 0.0
    for i in range(1, n):
        p_prev, p_cur = tp[i - 1] + fp[i - 1], tp[i] + fp[i]
        dtp = tp[i - 1] - tp[i]
        dp = p_prev - p_cur
        slope = dtp / max(dp, 0.0) if max(dp, 0.0) != 0 else 0.0
        intercept = tp[i] - slope * p_cur
        log_term = math.log(p_prev / p_cur) if (p_prev > 0 and p_cur > 0) else 0.0
        denominator = tp[i] + fn[i]
        if denominator != 0:
            total += slope * (dtp + intercept * log_term) / denominator
    return total


def keras_fast_path_buckets(pred: np.ndarray, num_thresholds: int = 100) -> np.ndarray:
    """Keras' ``_update_confusion_matrix_variables_optimized`` bucket of each prediction:
    float32 ``ceil(p * (n - 1)) - 1``, negative buckets raised to 0 (end thresholds with eps)."""
    p32 = np.clip(np.asarray(pred, dtype=np.float32), 0.0, 1.0)
    return np.maximum(np.ceil(p32 * np.float32(num_thresholds - 1)) - 1, 0).astype(np.int64)


def counts_from_buckets(buckets: np.ndarray, pos: np.ndarray, n: int) -> np.ndarray:
    pos_hist = np.bincount(buckets[pos], minlength=n).astype(np.float64)
    return np.cumsum(pos_hist[::-1])[::-1]


# ---------------------------------------------------------------------------- IoU


def test_iou_hand_computed() -> None:
    pred = np.array([[0.9, 0.6, 0.2], [0.51, 0.5, 0.0]])
    target = np.array([[1.0, 0.0, 1.0], [0.5, 1.0, 0.49]])
    # Predicted (> 0.5): (0,0), (0,1), (1,0). Positives (>= 0.5): (0,0), (0,2), (1,0), (1,1).
    # TP = 2 [(0,0), (1,0)], FP = 1 [(0,1)], FN = 2 [(0,2), (1,1)].
    c = iou_counts(pred, target)
    assert (c.tp, c.fp, c.fn) == (2.0, 1.0, 2.0)
    assert iou(pred, target) == pytest.approx(2 / 5)
    # pred == threshold is not positive; target == 0.5 is.
    assert iou(np.array([0.5]), np.array([0.5])) == 0.0
    assert iou(np.array([0.6]), np.array([0.5])) == 1.0


def test_iou_valid_mask_and_empty() -> None:
    pred = np.array([0.9, 0.9, 0.1])
    target = np.array([1.0, 0.0, 1.0])
    assert iou(pred, target) == pytest.approx(1 / 3)
    assert iou(pred, target, valid=np.array([True, False, False])) == 1.0
    assert math.isnan(iou(np.zeros(4), np.zeros(4)))
    assert iou(pred, target, threshold=0.95) == 0.0


# ----------------------------------------------------------------------- soft IoU


def test_soft_iou_hand_computed() -> None:
    pred = np.array([0.8, 0.5, 0.0, 0.3])
    target = np.array([1.0, 0.0, 1.0, 0.6])
    # g = [1, 0, 1, 1]; sum(p g) = 0.8 + 0.3 = 1.1; sum(p + g - p g) = 1.6 + 3 - 1.1 = 3.5
    assert soft_iou(pred, target) == pytest.approx(1.1 / 3.5)
    # Raw coverage as the soft target (Waymo's literal form): g = [1, 0, 1, 0.6]
    inter = 0.8 + 0.3 * 0.6
    assert soft_iou(pred, target, target_threshold=None) == pytest.approx(
        inter / (1.6 + 2.6 - inter)
    )
    assert soft_iou(np.zeros(3), np.zeros(3)) == 0.0  # Waymo: empty scenes score 0
    assert soft_iou(np.ones(3), np.ones(3)) == 1.0


# ------------------------------------------------------------------------- PR-AUC


def test_thresholds_are_keras() -> None:
    thr = pr_thresholds(100)
    assert thr.dtype == np.float32 and thr.shape == (100,)
    assert thr[0] == np.float32(-1e-7) and thr[-1] == np.float32(1 + 1e-7)
    np.testing.assert_array_equal(thr[1:-1], (np.arange(1, 99) / 99).astype(np.float32))
    assert np.all(np.diff(thr) > 0)


def test_pr_auc_test_vectors() -> None:
    rng = np.random.default_rng(0)
    target = (rng.random((4, 32, 32)) < 0.2).astype(np.float32)
    rate = float(target.mean())
    assert pr_auc(target, target) == pytest.approx(1.0, abs=1e-12)
    assert pr_auc(np.full_like(target, 0.5), target) == pytest.approx(rate, abs=1e-12)
    assert pr_auc(np.full_like(target, 0.0), target) == pytest.approx(rate, abs=1e-12)
    assert pr_auc(rng.random(target.shape), np.zeros_like(target)) == 0.0


def test_pr_auc_hand_computed_with_log_term() -> None:
    """Predictions 0.25 (positive), 0.25 (negative), 0.75 (positive).

    Buckets: 0.25 * 99 = 24.75 -> predicted positive at thresholds 0..24; 0.75 at 0..74.
    TP = 2 / 1 / 0 and P = 3 / 1 / 0 on thresholds [0, 24] / [25, 74] / [75, 99].
    i = 25: dTP = 1, dP = 2, slope = 1/2, intercept = 1 - 1/2 = 1/2, ln(3 / 1):
        increment = 1/2 * (1 + 1/2 ln 3) / 2.
    i = 75: dTP = 1, dP = 1, slope = 1, intercept = 0, P_i = 0 so the log term is 0:
        increment = 1 * 1 / 2.
    Sum 3/4 + ln(3)/8 = 0.8873 (average precision would give 0.8333).
    """
    got = pr_auc(np.array([0.25, 0.25, 0.75]), np.array([1.0, 0.0, 1.0]))
    assert got == pytest.approx(0.75 + math.log(3) / 8, abs=1e-12)


def test_pr_auc_keras_unit_test_vector() -> None:
    """Keras' own ``test_weighted_pr_interpolation``: 3 thresholds, y_pred [0, .5, .3, .9],
    y_true [0, 0, 1, 1], weights [1, 2, 3, 4] (here: each value repeated weight times);
    expected (0.5 * (3 + 2 ln 2.5) + 4) / 7."""
    pred = np.repeat([0.0, 0.5, 0.3, 0.9], [1, 2, 3, 4])
    target = np.repeat([0.0, 0.0, 1.0, 1.0], [1, 2, 3, 4])
    counts = pr_counts(pred, target, num_thresholds=3)
    np.testing.assert_array_equal(counts.tp, [7, 4, 0])
    np.testing.assert_array_equal(counts.fp, [3, 0, 0])
    np.testing.assert_array_equal(counts.fn, [0, 3, 7])
    expected = (0.5 * (3 + 2 * math.log(2.5)) + 4) / 7
    assert pr_auc(pred, target, num_thresholds=3) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_pr_auc_matches_literal_reference_on_random_data(seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape = (3, 40, 40)
    # Two-decimal predictions: many ties and exact 0 / 1, yet every value is >= 1e-4 away
    # from every k / 99 threshold, so the float32/float64 question does not arise here.
    pred = np.round(rng.beta(0.5, 0.5, size=shape), 2)
    target = (rng.random(shape) < 0.15 + 0.7 * pred).astype(np.float64)
    assert pr_auc(pred, target) == pytest.approx(literal_pr_auc(pred, target), abs=1e-9)
    counts = pr_counts(pred, target)
    assert pr_auc_from_counts(counts) == pytest.approx(literal_pr_auc(pred, target), abs=1e-9)
    for n in (3, 10, 200):
        assert pr_auc(pred, target, num_thresholds=n) == pytest.approx(
            literal_pr_auc(pred, target, n), abs=1e-9
        )


def test_counts_match_keras_fast_path_bucketing() -> None:
    rng = np.random.default_rng(11)
    pred = rng.random(200_000).astype(np.float32)
    pos = rng.random(pred.shape) < 0.3
    ours = pr_counts(pred, pos.astype(np.float32))
    np.testing.assert_array_equal(
        ours.tp, counts_from_buckets(keras_fast_path_buckets(pred), pos, 100)
    )
    np.testing.assert_array_equal(
        ours.fp, counts_from_buckets(keras_fast_path_buckets(pred), ~pos, 100)
    )


def test_predictions_next_to_thresholds_follow_keras() -> None:
    """At float32 thresholds and their neighbours the counts follow Keras' float32
    ``pred * (n - 1) > i``, which differs from ``pred > float32(i / (n - 1))`` for a few."""
    thr = pr_thresholds(100)
    inner = thr[1:-1]
    values = np.concatenate(
        [inner, np.nextafter(inner, np.float32(0)), np.nextafter(inner, np.float32(1)), [0, 1]]
    ).astype(np.float32)
    pos = np.ones(values.shape, dtype=bool)
    counts = pr_counts(values, pos.astype(np.float32))
    keras_tp = counts_from_buckets(keras_fast_path_buckets(values), pos, 100)
    np.testing.assert_array_equal(counts.tp, keras_tp)
    literal_tp = np.array([np.sum(values > t) for t in thr], dtype=np.float64)
    differing = np.flatnonzero(keras_tp != literal_tp)
    assert 0 < differing.size < 98  # only some thresholds, by at most one value each
    assert np.max(np.abs(keras_tp - literal_tp)) == 1


def test_pr_auc_valid_mask() -> None:
    pred = np.array([0.9, 0.8, 0.1, 0.2])
    target = np.array([1.0, 0.0, 0.0, 1.0])
    valid = np.array([True, False, True, False])
    assert pr_auc(pred, target, valid=valid) == pytest.approx(1.0)
    assert pr_auc(pred, target, valid=valid) == pr_auc(pred[valid], target[valid])


@pytest.mark.parametrize(
    ("pred", "target", "match"),
    [
        (np.array([0.5, 1.2]), np.array([0.0, 1.0]), "pred must hold probabilities"),
        (np.array([0.5, np.nan]), np.array([0.0, 1.0]), "pred must hold probabilities"),
        (np.array([0.5, 0.2]), np.array([0.0, 3.0]), "target must hold probabilities"),
        (np.array([0.5, 0.2]), np.array([0.0, 1.0, 1.0]), "same shape"),
        (np.array(["a"]), np.array([1.0]), "float array"),
    ],
)
def test_bad_inputs_raise(pred, target, match) -> None:
    for fn in (pr_auc, iou, soft_iou):
        with pytest.raises(MetricInputError, match=match):
            fn(pred, target)


def test_bad_parameters_raise() -> None:
    with pytest.raises(MetricInputError, match="num_thresholds"):
        pr_auc(np.zeros(2), np.zeros(2), num_thresholds=2)
    with pytest.raises(MetricInputError, match="threshold"):
        iou(np.zeros(2), np.zeros(2), threshold=1.5)
    with pytest.raises(MetricInputError, match="valid must be a bool"):
        iou(np.zeros(2), np.zeros(2), valid=np.ones(2))
    with pytest.raises(MetricInputError, match="valid must have shape"):
        iou(np.zeros(2), np.zeros(2), valid=np.ones(3, dtype=bool))


# ----------------------------------------------------------------------- properties

_grids = hnp.arrays(
    np.float64,
    st.tuples(st.integers(1, 6), st.integers(1, 6)),
    elements=st.floats(0.0, 1.0, allow_nan=False),
)


@settings(max_examples=80, deadline=None)
@given(pred=_grids, seed=st.integers(0, 2**31 - 1))
def test_metric_ranges(pred: np.ndarray, seed: int) -> None:
    target = (np.random.default_rng(seed).random(pred.shape) < 0.5).astype(np.float64)
    value = iou(pred, target)
    assert math.isnan(value) or 0.0 <= value <= 1.0
    assert 0.0 <= soft_iou(pred, target) <= 1.0
    assert -1e-12 <= pr_auc(pred, target) <= 1.0 + 1e-12


@settings(max_examples=80, deadline=None)
@given(target=_grids.map(lambda a: (a >= 0.5).astype(np.float64)))
def test_perfect_prediction_is_one(target: np.ndarray) -> None:
    if target.sum() == 0:
        assert pr_auc(target, target) == 0.0
        assert math.isnan(iou(target, target))
    else:
        assert pr_auc(target, target) == pytest.approx(1.0, abs=1e-12)
        assert iou(target, target) == 1.0
        assert soft_iou(target, target) == 1.0


@settings(max_examples=60, deadline=None)
@given(pred=_grids, seed=st.integers(0, 2**31 - 1))
def test_pr_auc_equals_literal_reference_property(pred: np.ndarray, seed: int) -> None:
    pred = np.round(pred, 2)  # keep away from float32 ties with k / 99
    target = (np.random.default_rng(seed).random(pred.shape) < 0.4).astype(np.float64)
    assert pr_auc(pred, target) == pytest.approx(literal_pr_auc(pred, target), abs=1e-9)


def test_matches_real_keras_when_installed() -> None:
    """Cross-check against ``keras.metrics.AUC`` itself (runs where Keras 3 is installed;
    verified with Keras 3.16 on the torch backend: max difference 1.1e-7 over 40 cases,
    Keras' float32 arithmetic)."""
    import os

    os.environ.setdefault("KERAS_BACKEND", "torch")
    keras = pytest.importorskip("keras")
    thr = pr_thresholds(100)[1:-1]
    ties = np.concatenate([thr, np.nextafter(thr, np.float32(0)), np.nextafter(thr, np.float32(1))])
    for seed in range(8):
        rng = np.random.default_rng(seed)
        n = 5000
        pred = rng.random(n).astype(np.float32) if seed % 2 else rng.choice(ties, n)
        target = (rng.random(n) < 0.1 + 0.6 * pred).astype(np.float32)
        metric = keras.metrics.AUC(curve="PR", num_thresholds=100, summation_method="interpolation")
        metric.update_state(target, pred)
        assert pr_auc(pred, target) == pytest.approx(float(metric.result()), abs=1e-6)


def test_rounding_outside_unit_interval_is_clipped_not_an_error() -> None:
    """A bilinear warp can give 1 + ulp; that is clipped, a real 1.01 is an error."""
    pred = np.array([1.0 + 1e-7, -1e-7, 0.7], dtype=np.float64)
    target = np.array([1.0, 0.0, 1.0])
    assert pr_auc(pred, target) == pr_auc(np.clip(pred, 0, 1), target)
    assert soft_iou(pred, target) == soft_iou(np.clip(pred, 0, 1), target)
    with pytest.raises(MetricInputError, match="pred must hold probabilities"):
        iou(np.array([1.01]), np.array([1.0]))
