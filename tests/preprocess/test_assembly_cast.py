"""The frame-by-frame float16 cast of the scene arrays equals numpy's astype bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from dogm_pipeline.preprocess.assembly import stack_as


def _awkward_float32(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random bit patterns (NaN aside) plus every float16 value, the float32 neighbours of
    each and the midpoints between float16 neighbours (where rounding to even decides)."""
    bits = rng.integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32).view(np.float32)
    halves = np.arange(2**16, dtype=np.uint32).astype(np.uint16).view(np.float16)
    halves = halves[np.isfinite(halves)].astype(np.float32)
    up, down = np.nextafter(halves, np.inf), np.nextafter(halves, -np.inf)
    h64 = np.sort(halves.astype(np.float64))
    mids = ((h64[1:] + h64[:-1]) / 2).astype(np.float32)
    edges = np.array([np.inf, -np.inf, 0.0, -0.0], np.float32)
    values = np.concatenate([bits, halves, up, down, mids, edges])
    return values[~np.isnan(values)]


def test_float16_cast_is_numpys_bit_for_bit() -> None:
    values = _awkward_float32(np.random.default_rng(0), 600_000)
    frames = list(values[: values.size // 6 * 6].reshape(3, 2, -1))  # 3 frames of (2, M)
    with np.errstate(over="ignore"):  # beyond float16's range: inf, in both
        got = stack_as(frames, np.float16)
        want = np.stack(frames).astype(np.float16)
    assert got.dtype == np.float16
    np.testing.assert_array_equal(got.view(np.uint16), want.view(np.uint16))


def test_other_casts_and_shapes() -> None:
    frames = [np.arange(6, dtype=np.int64).reshape(2, 3) + k for k in range(2)]
    np.testing.assert_array_equal(stack_as(frames, np.int32), np.stack(frames).astype(np.int32))
    with pytest.raises(ValueError, match="frame 1 has shape"):
        stack_as([np.zeros((2, 3), np.float32), np.zeros((1, 3), np.float32)], np.float16)
