"""Round trips of the allo-centric transform (hypothesis): moves by whole cells and quarter
turns are exact, there and back, values and velocity vectors alike."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dogm_pipeline.allocentric import resample_dogm
from dogm_pipeline.geometry import FlatPose, GridSpec

GRID = GridSpec(size_cells=40, resolution_m=0.25)


@settings(max_examples=40, deadline=None)
@given(
    dr=st.integers(-8, 8),
    dc=st.integers(-8, 8),
    quarter=st.integers(0, 3),
    seed=st.integers(0, 2**16),
    x0=st.integers(-20, 20),
    y0=st.integers(-20, 20),
)
def test_whole_cell_moves_and_quarter_turns_round_trip_exactly(
    dr: int, dc: int, quarter: int, seed: int, x0: int, y0: int
) -> None:
    rng = np.random.default_rng(seed)
    raw = rng.random((4, *GRID.shape)).astype(np.float32) + 0.05
    states = (raw / raw.sum(0, keepdims=True)).astype(np.float32)
    velocity = rng.normal(0, 3, (2, *GRID.shape)).astype(np.float32)
    res = GRID.resolution_m
    source = FlatPose(x_m=x0 * res, y_m=y0 * res, yaw_rad=0.0)
    target = FlatPose(x_m=(x0 + dr) * res, y_m=(y0 + dc) * res, yaw_rad=quarter * math.pi / 2)
    moved_s, moved_v = resample_dogm(
        states, velocity, GRID, source, GRID, target, samples_per_side=1
    )
    back_s, back_v = resample_dogm(moved_s, moved_v, GRID, target, GRID, source, samples_per_side=1)
    # cells of the source that stayed inside the target grid come back unchanged
    inside = back_s[3] < 1.0 - 1e-6
    assert inside.sum() >= (GRID.size_cells - 16) ** 2
    np.testing.assert_allclose(back_s[:, inside], states[:, inside], atol=1e-6)
    occupied = inside & ((states[1] + states[2]) > 0)
    np.testing.assert_allclose(back_v[:, occupied], velocity[:, occupied], atol=1e-4)
    # the speed is kept by every move (only the direction of the channels turns)
    np.testing.assert_allclose(
        np.hypot(*moved_v)[moved_s[3] < 1 - 1e-6].sum(),
        np.hypot(*velocity)[inside].sum(),
        rtol=1e-4,
    )
