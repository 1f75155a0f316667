"""Diversity of multimodal predictions: mean pairwise L1 distance between K samples.

A collapsed CVAE (FIERY's sigma collapse) draws K nearly identical futures; this figure
makes that visible next to the accuracy metrics of issue 5.
"""

from __future__ import annotations

import numpy as np

from predictor.metrics.inputs import MetricInputError


def pairwise_l1_sum(samples: np.ndarray) -> float:
    """``sum over pairs i < j of mean |s_i - s_j|`` over the cells, without forming pairs.

    Per cell, for the K values sorted ascending, ``sum_{i<j} |x_i - x_j| =
    sum_k x_(k) * (2k - K + 1)`` (k from 0), an O(K log K) sort instead of K^2 / 2 pairs.

    Args:
        samples: (K, ...) float, K >= 2 samples of the same grids.

    Returns:
        The sum over the K (K - 1) / 2 pairs of the per-pair mean absolute difference.
    """
    arr = np.asarray(samples, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[0] < 2:
        raise MetricInputError(f"samples must be (K, ...) with K >= 2, got shape {arr.shape}")
    k = arr.shape[0]
    ordered = np.sort(arr.reshape(k, -1), axis=0)
    coefficients = 2.0 * np.arange(k, dtype=np.float64) - (k - 1)
    per_cell = coefficients @ ordered  # (cells,) sum over pairs of |x_i - x_j|
    return float(per_cell.mean())


def sample_diversity(samples: np.ndarray) -> float:
    """Mean pairwise L1 distance between K samples: ``mean_{i<j} mean_cells |s_i - s_j|``.

    Args:
        samples: (K, ...) float probabilities, K >= 2 (e.g. (K, P, H, W) future grids of
            one window).

    Returns:
        A value in [0, 1] for probabilities; 0 when every sample is identical.
    """
    k = np.shape(samples)[0] if np.ndim(samples) else 0
    total = pairwise_l1_sum(samples)
    return total / (k * (k - 1) / 2)


class DiversityAccumulator:
    """Mean over windows of :func:`sample_diversity` (each window weighs the same)."""

    def __init__(self) -> None:
        self.total = 0.0
        self.num_windows = 0

    def update(self, samples: np.ndarray) -> None:
        """Add a batch: (B, K, ...) samples, K >= 2 per window."""
        arr = np.asarray(samples)
        if arr.ndim < 3:
            raise MetricInputError(f"samples must be (B, K, ...), got shape {arr.shape}")
        for window in arr:
            self.total += sample_diversity(window)
            self.num_windows += 1

    def merge(self, other: DiversityAccumulator) -> DiversityAccumulator:
        if not isinstance(other, DiversityAccumulator):
            raise MetricInputError(f"cannot merge {type(other).__name__} into diversity")
        self.total += other.total
        self.num_windows += other.num_windows
        return self

    def compute(self) -> float:
        """Mean diversity over windows; NaN when no window was added."""
        return self.total / self.num_windows if self.num_windows else float("nan")
