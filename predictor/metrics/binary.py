"""Binary grid metrics as pure functions: IoU, soft IoU and Keras-exact PR-AUC.

All take numpy arrays of any (matching) shape: ``pred`` holds probabilities in [0, 1];
``target`` holds ground-truth box coverage in [0, 1], of which cells with coverage >= 0.5
are the positives (CONVENTIONS.md §4). An optional bool ``valid`` mask of the same shape
restricts every metric to the cells where it is True. Counts are float64.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from predictor.metrics.inputs import (
    MetricInputError,
    as_mask,
    as_probabilities,
    check_same_shape,
    positives,
)

#: Positive threshold of the target coverage (CONVENTIONS.md §4).
TARGET_POSITIVE_THRESHOLD = 0.5
#: Keras' ``backend.epsilon()``, by which the end thresholds reach past 0 and 1.
KERAS_EPSILON = 1e-7


def _prepare(
    pred: np.ndarray, target: np.ndarray, valid: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Flat (pred, target) restricted to the valid cells, both range-checked."""
    shape = check_same_shape(pred=pred, target=target)
    mask = as_mask("valid", valid, shape)
    p = as_probabilities("pred", pred)
    g = as_probabilities("target", target)
    if mask is None:
        return p.reshape(-1), g.reshape(-1)
    return p[mask], g[mask]


# --------------------------------------------------------------------------- IoU


@dataclass(frozen=True, kw_only=True)
class ConfusionCounts:
    """True positives, false positives and false negatives of a thresholded grid (float64)."""

    tp: float
    fp: float
    fn: float


def iou_counts(
    pred: np.ndarray,
    target: np.ndarray,
    threshold: float = 0.5,
    valid: np.ndarray | None = None,
) -> ConfusionCounts:
    """TP, FP and FN of ``pred > threshold`` against ``target >= 0.5``.

    Args:
        pred: probabilities in [0, 1], any shape.
        target: coverage in [0, 1], same shape.
        threshold: a cell is predicted positive when ``pred > threshold``.
        valid: optional bool mask, same shape.
    """
    if not 0.0 <= threshold <= 1.0:
        raise MetricInputError(f"threshold must be in [0, 1], got {threshold}")
    p, g = _prepare(pred, target, valid)
    pred_pos = p > threshold
    true_pos = positives(g, TARGET_POSITIVE_THRESHOLD)
    tp = float(np.count_nonzero(pred_pos & true_pos))
    return ConfusionCounts(
        tp=tp,
        fp=float(np.count_nonzero(pred_pos)) - tp,
        fn=float(np.count_nonzero(true_pos)) - tp,
    )


def iou_from_counts(counts: ConfusionCounts) -> float:
    """``TP / (TP + FP + FN)``; NaN when the denominator is 0 (no positive predicted or true)."""
    union = counts.tp + counts.fp + counts.fn
    return counts.tp / union if union > 0 else float("nan")


def iou(
    pred: np.ndarray,
    target: np.ndarray,
    threshold: float = 0.5,
    valid: np.ndarray | None = None,
) -> float:
    """Intersection over union of ``pred > threshold`` and ``target >= 0.5``.

    Returns:
        TP / (TP + FP + FN) in [0, 1]; NaN when there is no positive at all, neither
        predicted nor true (the ratio is undefined there; a split-level IoU sums counts
        with :class:`~predictor.metrics.IoUAccumulator` and is NaN only for an empty split).
    """
    return iou_from_counts(iou_counts(pred, target, threshold, valid))


# ----------------------------------------------------------------------- soft IoU


@dataclass(frozen=True, kw_only=True)
class SoftIoUSums:
    """``sum(p * g)`` and ``sum(p + g - p * g)`` over the cells (float64)."""

    intersection: float
    union: float


def soft_iou_sums(
    pred: np.ndarray,
    target: np.ndarray,
    valid: np.ndarray | None = None,
    target_threshold: float | None = TARGET_POSITIVE_THRESHOLD,
) -> SoftIoUSums:
    """The two sums of the soft IoU; see :func:`soft_iou` for the arguments."""
    p, g = _prepare(pred, target, valid)
    p64 = p.astype(np.float64)
    if target_threshold is None:
        g64 = g.astype(np.float64)
    else:
        g64 = positives(g, target_threshold).astype(np.float64)
    intersection = float(np.dot(p64, g64))
    return SoftIoUSums(intersection=intersection, union=float(p64.sum() + g64.sum()) - intersection)


def soft_iou_from_sums(sums: SoftIoUSums) -> float:
    """``intersection / union``; 0 when the union is 0 (Waymo's ``divide_no_nan``)."""
    return sums.intersection / sums.union if sums.union > 0 else 0.0


def soft_iou(
    pred: np.ndarray,
    target: np.ndarray,
    valid: np.ndarray | None = None,
    target_threshold: float | None = TARGET_POSITIVE_THRESHOLD,
) -> float:
    """Waymo's soft IoU: ``sum(p * g) / sum(p + g - p * g)``.

    Args:
        pred: probabilities in [0, 1], any shape.
        target: coverage in [0, 1], same shape.
        valid: optional bool mask, same shape.
        target_threshold: ``g = target >= target_threshold`` (default 0.5, the positives of
            every other metric here); None uses the coverage itself as a soft ``g``, as
            Waymo does with its rendered occupancy.

    Returns:
        A value in [0, 1]; 0 when both grids are empty (Waymo: "scenes with empty
        ground-truth will have a score of 0").
    """
    return soft_iou_from_sums(soft_iou_sums(pred, target, valid, target_threshold))


# ------------------------------------------------------------------------ PR-AUC


def pr_thresholds(num_thresholds: int = 100) -> np.ndarray:
    """Keras' AUC thresholds ``[-eps] + [i / (n - 1) for i in 1..n-2] + [1 + eps]``.

    Returned as float32, the dtype Keras compares in (its metric variables are float32).

    Args:
        num_thresholds: n >= 3.

    Returns:
        (n,) float32, strictly increasing.
    """
    if num_thresholds < 3:
        raise MetricInputError(f"num_thresholds must be >= 3, got {num_thresholds}")
    inner = [i / (num_thresholds - 1) for i in range(1, num_thresholds - 1)]
    return np.array([-KERAS_EPSILON, *inner, 1.0 + KERAS_EPSILON], dtype=np.float32)


@dataclass(frozen=True, kw_only=True)
class PRCounts:
    """Per-threshold confusion counts of :func:`pr_thresholds` (float64, shape (n,)).

    ``tp[i]`` counts the positives with ``pred > thresholds[i]``; ``fp[i]`` the negatives
    with ``pred > thresholds[i]``; ``fn[i]`` the positives with ``pred <= thresholds[i]``
    (the comparison in Keras' float32 arithmetic, see :func:`pr_counts`).
    """

    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray

    @property
    def num_thresholds(self) -> int:
        return int(self.tp.shape[0])

    def __add__(self, other: PRCounts) -> PRCounts:
        if other.num_thresholds != self.num_thresholds:
            raise MetricInputError(
                f"cannot add PR counts of {self.num_thresholds} and "
                f"{other.num_thresholds} thresholds"
            )
        return PRCounts(tp=self.tp + other.tp, fp=self.fp + other.fp, fn=self.fn + other.fn)

    @staticmethod
    def zeros(num_thresholds: int) -> PRCounts:
        z = np.zeros(num_thresholds, dtype=np.float64)
        return PRCounts(tp=z.copy(), fp=z.copy(), fn=z.copy())


def pr_counts(
    pred: np.ndarray,
    target: np.ndarray,
    num_thresholds: int = 100,
    valid: np.ndarray | None = None,
) -> PRCounts:
    """Confusion counts at every Keras threshold, from one histogram of the predictions.

    Keras' own arithmetic (``_update_confusion_matrix_variables_optimized``, the path
    ``AUC(num_thresholds=n)`` takes): each prediction, cast to float32, goes to bucket
    ``max(ceil(pred * (n - 1)) - 1, 0)``, and ``tp[i]`` is the reversed cumulative sum of
    the positives' bucket histogram (one ``bincount``, no loop over thresholds). This is
    "``pred > thresholds[i]``" evaluated as ``pred * (n - 1) > i`` in float32: it differs
    from comparing with the float32 threshold ``i / (n - 1)`` only for predictions within
    an ulp of a threshold (about 1 in 10^6 uniform values), where it follows Keras.
    Counts are float64 (Keras' float32 counters stop being exact past 2^24 cells, a few
    hundred windows of 240 x 240). Keras clips predictions into [0, 1]; here values more
    than 1e-5 outside raise (closer ones, float rounding, are clipped).

    Args:
        pred: probabilities in [0, 1], any shape.
        target: coverage in [0, 1], same shape; positives are ``target >= 0.5``.
        num_thresholds: n, as in ``keras.metrics.AUC(num_thresholds=n)``.
        valid: optional bool mask, same shape.
    """
    if num_thresholds < 3:
        raise MetricInputError(f"num_thresholds must be >= 3, got {num_thresholds}")
    p, g = _prepare(pred, target, valid)
    label = positives(g, TARGET_POSITIVE_THRESHOLD)
    bucket = _keras_buckets(p.astype(np.float32, copy=False), num_thresholds)
    hist = np.bincount(2 * bucket + label.astype(np.int64), minlength=2 * num_thresholds).reshape(
        num_thresholds, 2
    )
    neg_per_bucket = hist[:, 0].astype(np.float64)
    pos_per_bucket = hist[:, 1].astype(np.float64)
    tp = np.cumsum(pos_per_bucket[::-1])[::-1]
    fp = np.cumsum(neg_per_bucket[::-1])[::-1]
    return PRCounts(tp=tp, fp=fp, fn=pos_per_bucket.sum() - tp)


def _keras_buckets(p32: np.ndarray, num_thresholds: int) -> np.ndarray:
    """Keras' bucket of each prediction: float32 ``ceil(p * (n - 1)) - 1``, at least 0.

    Bucket b means predicted positive at thresholds 0..b, i.e. ``p * (n - 1) > i`` in
    float32 for i >= 1 (and always at the -eps threshold, never at 1 + eps).
    """
    bucket = np.ceil(p32 * np.float32(num_thresholds - 1)).astype(np.int32)
    bucket -= 1
    np.maximum(bucket, 0, out=bucket)
    return bucket


def _divide_no_nan(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """``num / den`` with 0 wherever ``den == 0`` (TensorFlow's ``divide_no_nan``)."""
    safe = np.where(den == 0, 1.0, den)
    return np.where(den == 0, 0.0, num / safe)


def pr_auc_from_counts(counts: PRCounts) -> float:
    """Area under the PR curve by Davis-Goadrich interpolation, exactly as Keras.

    For consecutive thresholds i-1, i with ``P = TP + FP``: ``dTP = TP[i-1] - TP[i]``,
    ``dP = P[i-1] - P[i]``, ``slope = dTP / max(dP, 0)``, ``intercept = TP[i] - slope *
    P[i]``, increment ``slope * (dTP + intercept * ln(P[i-1] / P[i])) / (TP[i] + FN[i])``;
    the log term is 0 where either P is 0 and every division by 0 gives 0.

    Returns:
        The sum of the increments; 0 when there is no positive.
    """
    tp, fp, fn = counts.tp, counts.fp, counts.fn
    p = tp + fp
    dtp = tp[:-1] - tp[1:]
    dp = p[:-1] - p[1:]
    slope = _divide_no_nan(dtp, np.maximum(dp, 0.0))
    intercept = tp[1:] - slope * p[1:]
    both_positive = (p[:-1] > 0) & (p[1:] > 0)
    ratio = np.where(both_positive, _divide_no_nan(p[:-1], np.maximum(p[1:], 0.0)), 1.0)
    increment = _divide_no_nan(
        slope * (dtp + intercept * np.log(ratio)), np.maximum(tp[1:] + fn[1:], 0.0)
    )
    return float(increment.sum())


def pr_auc(
    pred: np.ndarray,
    target: np.ndarray,
    num_thresholds: int = 100,
    valid: np.ndarray | None = None,
) -> float:
    """PR-AUC as ``keras.metrics.AUC(curve="PR", num_thresholds=n,
    summation_method="interpolation")``, the number of the Waymo occupancy-flow metrics.

    Not average precision: sklearn's and torchmetrics' AP give other numbers.

    Args:
        pred: probabilities in [0, 1], any shape.
        target: coverage in [0, 1], same shape; positives are ``target >= 0.5``.
        num_thresholds: n, default 100.
        valid: optional bool mask, same shape.

    Returns:
        A value in [0, 1]: 1.0 for a perfect prediction, the positive rate for a constant
        prediction, 0 when there is no positive.
    """
    return pr_auc_from_counts(pr_counts(pred, target, num_thresholds, valid))
