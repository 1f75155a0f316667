"""Evaluation metrics of the predictor (CONVENTIONS.md §6), on numpy arrays.

Pure functions (one grid or batch at a time):
    ``iou``, ``soft_iou``, ``pr_auc`` (Keras-exact), with their count helpers
    ``iou_counts``, ``soft_iou_sums``, ``pr_counts``, ``pr_auc_from_counts``,
    ``pr_thresholds``; ``flow_grounded_occupancy``.
Streaming accumulators (``update``/``merge``/``compute``, float64 state):
    ``IoUAccumulator``, ``PRAUCAccumulator``, ``SoftIoUAccumulator``, ``EPEAccumulator``,
    ``FlowGroundedAccumulator``, ``RetentionAccumulator``, ``DiversityAccumulator``
    (``sample_diversity``: mean pairwise L1 between multimodal samples).
A whole evaluation: ``MetricSuite`` / ``MetricSuiteConfig`` (with the moving-vehicle
metrics of ``predictor.metrics.moving`` beside the all-vehicle ones); ``results_markdown`` /
``comparison_markdown`` for tables laid out like the paper's Tables I and II, and
``json_safe`` for strict JSON (NaN -> null).
"""

from predictor.metrics.accumulators import (
    EPEAccumulator,
    FlowGroundedAccumulator,
    IoUAccumulator,
    PRAUCAccumulator,
    SoftIoUAccumulator,
    flow_grounded_occupancy,
)
from predictor.metrics.binary import (
    ConfusionCounts,
    PRCounts,
    SoftIoUSums,
    iou,
    iou_counts,
    iou_from_counts,
    pr_auc,
    pr_auc_from_counts,
    pr_counts,
    pr_thresholds,
    soft_iou,
    soft_iou_from_sums,
    soft_iou_sums,
)
from predictor.metrics.diversity import DiversityAccumulator, sample_diversity
from predictor.metrics.grids import GRID_KINDS, step_keys
from predictor.metrics.inputs import MetricInputError
from predictor.metrics.report import comparison_markdown, json_safe, results_markdown
from predictor.metrics.retention import RetentionAccumulator
from predictor.metrics.suite import MetricSuite, MetricSuiteConfig

__all__ = [
    "GRID_KINDS",
    "ConfusionCounts",
    "DiversityAccumulator",
    "EPEAccumulator",
    "FlowGroundedAccumulator",
    "IoUAccumulator",
    "MetricInputError",
    "MetricSuite",
    "MetricSuiteConfig",
    "PRAUCAccumulator",
    "PRCounts",
    "RetentionAccumulator",
    "SoftIoUAccumulator",
    "SoftIoUSums",
    "comparison_markdown",
    "flow_grounded_occupancy",
    "iou",
    "iou_counts",
    "iou_from_counts",
    "json_safe",
    "pr_auc",
    "pr_auc_from_counts",
    "pr_counts",
    "pr_thresholds",
    "results_markdown",
    "sample_diversity",
    "soft_iou",
    "soft_iou_from_sums",
    "soft_iou_sums",
    "step_keys",
]
