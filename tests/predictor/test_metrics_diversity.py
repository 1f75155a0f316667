"""Diversity of multimodal samples: mean pairwise L1, by the sorted formula."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from predictor.metrics import DiversityAccumulator, MetricInputError, sample_diversity


def _brute_force(samples: np.ndarray) -> float:
    pairs = list(itertools.combinations(range(samples.shape[0]), 2))
    return float(np.mean([np.mean(np.abs(samples[i] - samples[j])) for i, j in pairs]))


def test_hand_computed() -> None:
    # Three one-cell samples 0, 0.5, 1: pairs differ by 0.5, 1, 0.5 -> mean 2/3.
    assert sample_diversity(np.array([[0.0], [0.5], [1.0]])) == pytest.approx(2 / 3)
    assert sample_diversity(np.ones((5, 2, 3))) == 0.0  # a collapsed CVAE


@settings(max_examples=40, deadline=None)
@given(k=st.integers(2, 7), seed=st.integers(0, 2**31 - 1))
def test_equals_brute_force_over_pairs(k: int, seed: int) -> None:
    samples = np.random.default_rng(seed).random((k, 3, 4, 5))
    assert sample_diversity(samples) == pytest.approx(_brute_force(samples), abs=1e-12)


def test_accumulator_means_over_windows_and_merges() -> None:
    rng = np.random.default_rng(0)
    batch = rng.random((3, 4, 2, 6, 6))
    acc = DiversityAccumulator()
    acc.update(batch[:2])
    other = DiversityAccumulator()
    other.update(batch[2:])
    got = acc.merge(other).compute()
    assert got == pytest.approx(np.mean([_brute_force(w) for w in batch]), abs=1e-12)
    assert math.isnan(DiversityAccumulator().compute())


def test_bad_shapes() -> None:
    with pytest.raises(MetricInputError, match="K >= 2"):
        sample_diversity(np.zeros((1, 4, 4)))
    with pytest.raises(MetricInputError, match=r"\(B, K, \.\.\.\)"):
        DiversityAccumulator().update(np.zeros((3, 4)))
