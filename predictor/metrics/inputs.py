"""Input checks shared by the metric functions; each error names the offending argument."""

from __future__ import annotations

import numpy as np

from predictor.errors import PredictorError


class MetricInputError(PredictorError, ValueError):
    """A metric got arrays of the wrong shape, dtype or range."""


#: How far outside [0, 1] a probability may stray by float rounding (a bilinear warp's
#: four weights can sum to 1 + ulp) before it is an error; such values are clipped.
PROBABILITY_TOLERANCE = 1e-5


def as_probabilities(name: str, values: np.ndarray) -> np.ndarray:
    """``values`` as a float array, checked finite and inside [0, 1].

    Values within ``PROBABILITY_TOLERANCE`` outside [0, 1] are clipped into it (float
    rounding); anything further out, or NaN, is an input error.

    Args:
        name: argument name used in the error message.
        values: array of any shape; bool and integer arrays are cast to float32.

    Returns:
        The values as a floating array (no copy when already floating and in range).

    Raises:
        MetricInputError: a value is NaN, infinite or outside [0, 1].
    """
    arr = np.asarray(values)
    if arr.dtype == np.bool_ or np.issubdtype(arr.dtype, np.integer):
        arr = arr.astype(np.float32)
    elif not np.issubdtype(arr.dtype, np.floating):
        raise MetricInputError(f"{name} must be a float array of probabilities, got {arr.dtype}")
    if arr.size:
        lo, hi = float(arr.min()), float(arr.max())
        # NaN compares false, so it is caught here too.
        if not (lo >= -PROBABILITY_TOLERANCE and hi <= 1.0 + PROBABILITY_TOLERANCE):
            raise MetricInputError(
                f"{name} must hold probabilities in [0, 1] (no NaN), got min={lo}, max={hi}; "
                "apply a sigmoid to logits before computing metrics"
            )
        if lo < 0.0 or hi > 1.0:
            arr = np.clip(arr, 0.0, 1.0)
    return arr


def check_same_shape(**arrays: np.ndarray | None) -> tuple[int, ...]:
    """The common shape of the given arrays (``None`` entries are skipped).

    Raises:
        MetricInputError: two arrays differ in shape; the message lists all shapes.
    """
    shapes = {k: np.shape(v) for k, v in arrays.items() if v is not None}
    distinct = set(shapes.values())
    if len(distinct) > 1:
        listed = ", ".join(f"{k}={s}" for k, s in shapes.items())
        raise MetricInputError(f"arrays must have the same shape, got {listed}")
    return next(iter(distinct)) if distinct else ()


def as_mask(name: str, valid: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray | None:
    """``valid`` as a bool array of ``shape`` (or None when not given).

    Raises:
        MetricInputError: ``valid`` is not boolean or has another shape.
    """
    if valid is None:
        return None
    mask = np.asarray(valid)
    if mask.dtype != np.bool_:
        raise MetricInputError(f"{name} must be a bool array, got dtype {mask.dtype}")
    if mask.shape != shape:
        raise MetricInputError(f"{name} must have shape {shape}, got {mask.shape}")
    return mask


def positives(target: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """Cells that count as positives for the metrics: ``target >= threshold``.

    Box coverage of at least half a cell makes a positive (CONVENTIONS.md §4).
    """
    return np.asarray(target) >= threshold
