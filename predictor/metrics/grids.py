"""Per-step sequences of the grid metrics, and the layout of their results.

A :class:`GridMetrics` holds IoU, PR-AUC and soft IoU accumulators for each future step of
one kind of grid; :func:`step_sequence` lays per-step values out as the results do:
``{"steps": {"t+1": {...}, ..., "t+P": {...}}, "mean": {...}}``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from predictor.metrics.accumulators import IoUAccumulator, PRAUCAccumulator, SoftIoUAccumulator

if TYPE_CHECKING:
    from predictor.metrics.suite import MetricSuiteConfig

#: The two kinds of predicted future grids: the semantic head Y_hat and the warped W.
GRID_KINDS = ("semantic", "warped")


def step_keys(num_future_steps: int) -> list[str]:
    """``["t+1", ..., "t+P"]``, the per-step keys of the results."""
    return [f"t+{k}" for k in range(1, num_future_steps + 1)]


class GridMetrics:
    """IoU, PR-AUC and soft IoU of one sequence of grids (one accumulator set per step)."""

    def __init__(self, config: MetricSuiteConfig, num_steps: int) -> None:
        self.iou = [IoUAccumulator(config.iou_threshold) for _ in range(num_steps)]
        self.auc = [PRAUCAccumulator(config.num_thresholds) for _ in range(num_steps)]
        self.soft = [SoftIoUAccumulator(config.soft_iou_target_threshold) for _ in range(num_steps)]

    def update(
        self, step: int, pred: np.ndarray, target: np.ndarray, valid: np.ndarray | None = None
    ) -> None:
        """Add one batch of one step; ``valid`` (bool, same shape) restricts the cells."""
        self.iou[step].update(pred, target, valid)
        self.auc[step].update(pred, target, valid)
        self.soft[step].update(pred, target, valid)

    def merge(self, other: GridMetrics) -> None:
        for iou_acc, other_iou in zip(self.iou, other.iou, strict=True):
            iou_acc.merge(other_iou)
        for auc_acc, other_auc in zip(self.auc, other.auc, strict=True):
            auc_acc.merge(other_auc)
        for soft_acc, other_soft in zip(self.soft, other.soft, strict=True):
            soft_acc.merge(other_soft)

    def step_curve(self, step: int) -> dict[str, list[float]]:
        """The PR counts of one step at every threshold (``tp``, ``fp``, ``fn`` lists)."""
        counts = self.auc[step].counts
        return {"tp": counts.tp.tolist(), "fp": counts.fp.tolist(), "fn": counts.fn.tolist()}

    def step_values(self, step: int) -> dict[str, float]:
        return {
            "iou": self.iou[step].compute(),
            "pr_auc": self.auc[step].compute(),
            "pr_auc_batch_mean": self.auc[step].compute_batch_mean(),
            "soft_iou": self.soft[step].compute(),
            "soft_iou_batch_mean": self.soft[step].compute_batch_mean(),
        }


def mean_of_steps(steps: dict[str, dict[str, float]]) -> dict[str, float]:
    """Plain mean over steps of every numeric entry (counts are summed instead)."""
    values = list(steps.values())
    out: dict[str, float] = {}
    for key in values[0]:
        column = [float(v[key]) for v in values]
        out[key] = float(np.sum(column)) if key.startswith("num_") else float(np.mean(column))
    return out


def step_sequence(per_step: list[dict[str, float]], num_steps: int) -> dict[str, Any]:
    steps = dict(zip(step_keys(num_steps), per_step, strict=True))
    return {"steps": steps, "mean": mean_of_steps(steps)}


def grid_results(
    present: GridMetrics,
    grids: dict[str, GridMetrics],
    epe: list[Any],
    seen: set[str],
    num_steps: int,
) -> dict[str, Any]:
    """The ``present``, ``semantic``, ``warped`` and ``epe`` sections of a results dict, each
    None when its kind is not in ``seen`` (``epe``: accumulators with ``compute()``)."""
    results: dict[str, Any] = {"present": present.step_values(0) if "present" in seen else None}
    for kind in GRID_KINDS:
        results[kind] = (
            step_sequence([grids[kind].step_values(k) for k in range(num_steps)], num_steps)
            if kind in seen
            else None
        )
    results["epe"] = (
        step_sequence([acc.compute() for acc in epe], num_steps) if "epe" in seen else None
    )
    return results
