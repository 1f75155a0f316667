"""The float16 cast of the stored arrays equals numpy's astype bit for bit."""

from __future__ import annotations

import numpy as np

from data_schemas import v1
from dogm_pipeline.storage.zarr_store import as_stored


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
    spec = v1.scene_array("states")
    assert spec.dtype == "float16"
    values = _awkward_float32(np.random.default_rng(0), 600_000)
    frame = values[: values.size // 2 * 2].reshape(2, -1)[:, ::-1]  # not contiguous either
    with np.errstate(over="ignore"):  # beyond float16's range: inf, in both
        got = as_stored(spec, frame)
        want = frame.astype(np.float16)
    assert got.dtype == np.float16 and got.shape == want.shape
    np.testing.assert_array_equal(got.view(np.uint16), want.view(np.uint16))


def test_other_casts_copy_only_when_needed() -> None:
    instance = v1.scene_array("instance")
    ids = np.arange(6, dtype=np.int64).reshape(2, 3)
    np.testing.assert_array_equal(as_stored(instance, ids), ids.astype(np.int32))
    assert as_stored(instance, ids).dtype == np.int32
    same = np.zeros((2, 3), np.int32)
    assert as_stored(instance, same) is same
    assert as_stored(v1.scene_array("states"), np.zeros((0, 4), np.float32)).dtype == np.float16
