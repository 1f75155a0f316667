"""Streaming accumulators of the grid metrics, mergeable across evaluation workers.

Each accumulator has ``update(...)`` (one batch, numpy arrays), ``compute()`` and
``merge(other)`` (adds another worker's state in place and returns self), so that
``a.update(x); a.update(y)`` equals ``a.update(x); b.update(y); a.merge(b)``. States are
float64 sums, exact for integer counts up to 2^53. Accumulators pickle, so workers can
``torch.distributed.all_gather_object`` them and merge.
"""

from __future__ import annotations

import numpy as np

from data_schemas import v1
from predictor.metrics.binary import (
    ConfusionCounts,
    PRCounts,
    SoftIoUSums,
    iou_counts,
    iou_from_counts,
    pr_auc_from_counts,
    pr_counts,
    soft_iou_from_sums,
    soft_iou_sums,
)
from predictor.metrics.inputs import MetricInputError, as_mask, as_probabilities, check_same_shape

#: Cell size of the output grid (CONVENTIONS.md §2), for EPE in metres.


def _check_kind(self: object, other: object) -> None:
    if type(other) is not type(self):
        raise MetricInputError(f"cannot merge {type(other).__name__} into {type(self).__name__}")


class IoUAccumulator:
    """IoU of ``pred > threshold`` against ``target >= 0.5`` with TP, FP, FN summed over a split."""

    def __init__(self, threshold: float = 0.5) -> None:
        if not 0.0 <= threshold <= 1.0:
            raise MetricInputError(f"threshold must be in [0, 1], got {threshold}")
        self.threshold = threshold
        self.tp = 0.0
        self.fp = 0.0
        self.fn = 0.0

    def update(self, pred: np.ndarray, target: np.ndarray, valid: np.ndarray | None = None) -> None:
        """Add one batch: ``pred`` probabilities, ``target`` coverage, same shape."""
        c = iou_counts(pred, target, self.threshold, valid)
        self.tp += c.tp
        self.fp += c.fp
        self.fn += c.fn

    def merge(self, other: IoUAccumulator) -> IoUAccumulator:
        _check_kind(self, other)
        if other.threshold != self.threshold:
            raise MetricInputError(
                f"cannot merge IoU at threshold {other.threshold} into {self.threshold}"
            )
        self.tp += other.tp
        self.fp += other.fp
        self.fn += other.fn
        return self

    def compute(self) -> float:
        """The split IoU; NaN when nothing positive was seen, predicted or true."""
        return iou_from_counts(ConfusionCounts(tp=self.tp, fp=self.fp, fn=self.fn))


class PRAUCAccumulator:
    """Keras-exact PR-AUC, two ways: streaming counts over the split, and Waymo's mean of
    per-batch values (each ``update`` call is one batch)."""

    def __init__(self, num_thresholds: int = 100) -> None:
        self.counts = PRCounts.zeros(num_thresholds)
        self.num_thresholds = self.counts.num_thresholds
        self.batch_auc_sum = 0.0
        self.num_batches = 0

    def update(self, pred: np.ndarray, target: np.ndarray, valid: np.ndarray | None = None) -> None:
        """Add one batch: ``pred`` probabilities, ``target`` coverage, same shape."""
        batch = pr_counts(pred, target, self.num_thresholds, valid)
        self.counts = self.counts + batch
        self.batch_auc_sum += pr_auc_from_counts(batch)
        self.num_batches += 1

    def merge(self, other: PRAUCAccumulator) -> PRAUCAccumulator:
        _check_kind(self, other)
        self.counts = self.counts + other.counts
        self.batch_auc_sum += other.batch_auc_sum
        self.num_batches += other.num_batches
        return self

    def compute(self) -> float:
        """PR-AUC of the counts summed over every batch (the reported number)."""
        return pr_auc_from_counts(self.counts)

    def compute_batch_mean(self) -> float:
        """Mean of the per-batch PR-AUCs (Waymo's ``_mean`` over batches); NaN when empty."""
        return self.batch_auc_sum / self.num_batches if self.num_batches else float("nan")


class SoftIoUAccumulator:
    """Soft IoU with both sums taken over the split, plus Waymo's per-batch mean."""

    def __init__(self, target_threshold: float | None = 0.5) -> None:
        self.target_threshold = target_threshold
        self.intersection = 0.0
        self.union = 0.0
        self.batch_sum = 0.0
        self.num_batches = 0

    def update(self, pred: np.ndarray, target: np.ndarray, valid: np.ndarray | None = None) -> None:
        """Add one batch; see :func:`~predictor.metrics.soft_iou` for ``target_threshold``."""
        s = soft_iou_sums(pred, target, valid, self.target_threshold)
        self.intersection += s.intersection
        self.union += s.union
        self.batch_sum += soft_iou_from_sums(s)
        self.num_batches += 1

    def merge(self, other: SoftIoUAccumulator) -> SoftIoUAccumulator:
        _check_kind(self, other)
        if other.target_threshold != self.target_threshold:
            raise MetricInputError("cannot merge soft IoUs with different target_threshold")
        self.intersection += other.intersection
        self.union += other.union
        self.batch_sum += other.batch_sum
        self.num_batches += other.num_batches
        return self

    def compute(self) -> float:
        """Split soft IoU; 0 when both sums are 0."""
        return soft_iou_from_sums(SoftIoUSums(intersection=self.intersection, union=self.union))

    def compute_batch_mean(self) -> float:
        """Mean of per-batch soft IoUs (Waymo); NaN when empty."""
        return self.batch_sum / self.num_batches if self.num_batches else float("nan")


class EPEAccumulator:
    """End-point error of flow: mean L2 norm of ``pred - target`` over valid GT flow cells.

    Reported over every valid cell (the paper's vehicle cells with flow) and, as Waymo
    does, over the valid cells whose GT flow is non-zero (a parked car's zero flow is easy).
    Flows are in cells of the grid (convert the model's normalised flow first with
    :func:`predictor.warp.flow_normalised_to_cells`); metres multiply by the resolution.
    """

    def __init__(self, resolution_m: float = v1.GRID_RESOLUTION_M) -> None:
        if not resolution_m > 0:
            raise MetricInputError(f"resolution_m must be > 0, got {resolution_m}")
        self.resolution_m = resolution_m
        self.sum_epe_cells = 0.0
        self.count = 0.0
        self.sum_epe_moving_cells = 0.0
        self.count_moving = 0.0

    def update(
        self,
        pred_flow_cells: np.ndarray,
        target_flow_cells: np.ndarray,
        valid: np.ndarray | None = None,
    ) -> None:
        """Add one batch.

        Args:
            pred_flow_cells: (..., 2, H, W) float, cells, grid axes (col, row).
            target_flow_cells: same shape, the GT backward flow.
            valid: (..., H, W) bool, where the GT flow is defined (default: everywhere).
        """
        check_same_shape(pred_flow_cells=pred_flow_cells, target_flow_cells=target_flow_cells)
        pred = np.asarray(pred_flow_cells, dtype=np.float64)
        target = np.asarray(target_flow_cells, dtype=np.float64)
        if pred.ndim < 3 or pred.shape[-3] != 2:
            raise MetricInputError(
                f"pred_flow_cells must be (..., 2, H, W), got shape {pred.shape}"
            )
        if not (np.isfinite(pred).all() and np.isfinite(target).all()):
            raise MetricInputError("pred_flow_cells and target_flow_cells must be finite")
        cell_shape = pred.shape[:-3] + pred.shape[-2:]
        mask = as_mask("valid", valid, cell_shape)
        if mask is None:
            mask = np.ones(cell_shape, dtype=bool)
        epe = np.hypot(
            pred[..., 0, :, :] - target[..., 0, :, :], pred[..., 1, :, :] - target[..., 1, :, :]
        )
        moving = mask & ((target[..., 0, :, :] != 0) | (target[..., 1, :, :] != 0))
        self.sum_epe_cells += float(epe[mask].sum())
        self.count += float(np.count_nonzero(mask))
        self.sum_epe_moving_cells += float(epe[moving].sum())
        self.count_moving += float(np.count_nonzero(moving))

    def merge(self, other: EPEAccumulator) -> EPEAccumulator:
        _check_kind(self, other)
        if other.resolution_m != self.resolution_m:
            raise MetricInputError("cannot merge EPEs of different resolution_m")
        self.sum_epe_cells += other.sum_epe_cells
        self.count += other.count
        self.sum_epe_moving_cells += other.sum_epe_moving_cells
        self.count_moving += other.count_moving
        return self

    def compute(self) -> dict[str, float]:
        """``epe_cells``, ``epe_m`` over valid cells; ``epe_moving_cells``, ``epe_moving_m``
        over valid cells with non-zero GT flow (NaN when there are none); and both counts."""
        nan = float("nan")
        epe = self.sum_epe_cells / self.count if self.count else nan
        moving = self.sum_epe_moving_cells / self.count_moving if self.count_moving else nan
        return {
            "epe_cells": epe,
            "epe_m": epe * self.resolution_m,
            "epe_moving_cells": moving,
            "epe_moving_m": moving * self.resolution_m,
            "num_cells": self.count,
            "num_moving_cells": self.count_moving,
        }


def flow_grounded_occupancy(
    *, pred_occupancy: np.ndarray, warped_origin_occupancy: np.ndarray
) -> np.ndarray:
    """Waymo's flow-grounded prediction ``O_hat_{t+k} * warp(O_{t+k-1}, F_hat_{t+k})``.

    Args:
        pred_occupancy: (..., H, W) predicted occupancy probabilities at t+k.
        warped_origin_occupancy: (..., H, W) the GT occupancy at t+k-1 already warped by
            the predicted flow of t+k (:func:`predictor.warp.backward_warp`), in [0, 1].

    Returns:
        (..., H, W) float, high only where both the occupancy head and the flow agree. It is
        the *prediction* argument of the metrics; the GT occupancy at t+k is the target.
        (Forks of Waymo's code from before 2022-05 passed it as the target: keyword-only
        arguments here keep the order from being swapped silently.)
    """
    check_same_shape(pred_occupancy=pred_occupancy, warped_origin_occupancy=warped_origin_occupancy)
    p = as_probabilities("pred_occupancy", pred_occupancy)
    w = as_probabilities("warped_origin_occupancy", warped_origin_occupancy)
    return p * w


class FlowGroundedAccumulator:
    """PR-AUC and soft IoU of the flow-grounded occupancy against the GT occupancy at t+k."""

    def __init__(self, num_thresholds: int = 100, target_threshold: float | None = 0.5) -> None:
        self.auc = PRAUCAccumulator(num_thresholds)
        self.soft_iou = SoftIoUAccumulator(target_threshold)

    def update(
        self,
        *,
        pred_occupancy: np.ndarray,
        warped_origin_occupancy: np.ndarray,
        target_occupancy: np.ndarray,
        valid: np.ndarray | None = None,
    ) -> None:
        """Add one batch (all (..., H, W), see :func:`flow_grounded_occupancy`)."""
        grounded = flow_grounded_occupancy(
            pred_occupancy=pred_occupancy, warped_origin_occupancy=warped_origin_occupancy
        )
        self.auc.update(grounded, target_occupancy, valid)
        self.soft_iou.update(grounded, target_occupancy, valid)

    def merge(self, other: FlowGroundedAccumulator) -> FlowGroundedAccumulator:
        _check_kind(self, other)
        self.auc.merge(other.auc)
        self.soft_iou.merge(other.soft_iou)
        return self

    def compute(self) -> dict[str, float]:
        """``pr_auc`` (streaming), ``pr_auc_batch_mean``, ``soft_iou`` (streaming),
        ``soft_iou_batch_mean``."""
        return {
            "pr_auc": self.auc.compute(),
            "pr_auc_batch_mean": self.auc.compute_batch_mean(),
            "soft_iou": self.soft_iou.compute(),
            "soft_iou_batch_mean": self.soft_iou.compute_batch_mean(),
        }
