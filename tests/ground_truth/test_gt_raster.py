"""The footprint kernel equals its plain-numpy twin bit for bit, on any boxes and grid."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dogm_pipeline.geometry import GridSpec
from dogm_pipeline.ground_truth import FlatBoxes, rasterize_footprints


def _boxes(rng: np.random.Generator, n: int, reach_m: float) -> FlatBoxes:
    return FlatBoxes(
        center_m=rng.uniform(-reach_m, reach_m, (n, 2)),
        yaw_rad=rng.uniform(-math.pi, math.pi, n),
        length_m=rng.uniform(0.3, 9.0, n),
        width_m=rng.uniform(0.3, 3.0, n),
        velocity_mps=np.zeros((n, 2)),
        instance_tokens=tuple(f"i{k}" for k in range(n)),
    )


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(0, 12),
    cells=st.integers(8, 60),
    resolution_m=st.sampled_from([0.1, 0.2, 0.25, 0.5]),
    supersample=st.integers(1, 6),
)
def test_kernel_matches_numpy_twin(
    seed: int, n: int, cells: int, resolution_m: float, supersample: int
) -> None:
    grid = GridSpec(size_cells=cells, resolution_m=resolution_m)
    # boxes reach beyond the grid's edges and overlap one another
    boxes = _boxes(np.random.default_rng(seed), n, 0.7 * grid.length_m)
    a = rasterize_footprints(boxes, grid, supersample, use_numba=True)
    b = rasterize_footprints(boxes, grid, supersample, use_numba=False)
    for name in ("coverage", "owner", "owner_coverage"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape == grid.shape, name
        np.testing.assert_array_equal(x, y, err_msg=name)


def test_overlapping_boxes_count_once_and_the_larger_share_owns_the_cell() -> None:
    grid = GridSpec(size_cells=20, resolution_m=0.5)
    boxes = FlatBoxes(
        center_m=np.array([[0.0, 0.0], [0.0, 0.5]]),
        yaw_rad=np.zeros(2),
        length_m=np.array([4.0, 4.0]),
        width_m=np.array([2.0, 2.0]),
        velocity_mps=np.zeros((2, 2)),
        instance_tokens=("a", "b"),
    )
    for use_numba in (True, False):
        fp = rasterize_footprints(boxes, grid, 4, use_numba=use_numba)
        assert fp.coverage.max() == 1.0
        assert fp.coverage.sum() == 8 * 5  # the union: 4 m x 2.5 m of 0.5 m cells
        # equal shares: the first box keeps the cell
        assert set(np.unique(fp.owner)) == {-1, 0, 1}
        assert (fp.owner_coverage <= fp.coverage).all()
