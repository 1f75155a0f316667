"""Backward warping (CONVENTIONS.md §5): direction, the factor 2, non-square grids, parity."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from predictor.warp import (
    backward_warp,
    backward_warp_numpy,
    flow_cells_to_normalised,
    flow_normalised_to_cells,
    pixel_identity_grid,
    recursive_warp,
)


def _blob(height: int, width: int, row: int, col: int, size: int = 3) -> np.ndarray:
    grid = np.zeros((height, width), dtype=np.float64)
    grid[row : row + size, col : col + size] = 1.0
    return grid


def _uniform_flow_cells(height: int, width: int, d_col: float, d_row: float) -> np.ndarray:
    """(1, 2, H, W) backward flow in cells, the same vector on every cell."""
    flow = np.zeros((1, 2, height, width), dtype=np.float64)
    flow[0, 0] = d_col
    flow[0, 1] = d_row
    return flow


def _warp_cells_torch(src: np.ndarray, flow_cells: np.ndarray, dtype=torch.float64) -> np.ndarray:
    flow_norm = flow_cells_to_normalised(torch.from_numpy(flow_cells).to(dtype))
    out = backward_warp(torch.from_numpy(src).to(dtype)[None, None], flow_norm)
    return out[0, 0].numpy()


def _shift_zero_fill(grid: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """``grid`` moved by (rows, cols) cells, zeros where nothing moved in."""
    h, w = grid.shape
    out = np.zeros_like(grid)
    src_r = slice(max(0, -rows), min(h, h - rows))
    dst_r = slice(max(0, rows), min(h, h + rows))
    src_c = slice(max(0, -cols), min(w, w - cols))
    dst_c = slice(max(0, cols), min(w, w + cols))
    out[dst_r, dst_c] = grid[src_r, src_c]
    return out


def test_identity_grid_is_pixel_centres() -> None:
    grid = pixel_identity_grid(2, 4, dtype=torch.float64)
    assert grid.shape == (1, 2, 4, 2)
    np.testing.assert_allclose(grid[0, 0, :, 0].numpy(), [-0.75, -0.25, 0.25, 0.75])
    np.testing.assert_allclose(grid[0, :, 0, 1].numpy(), [-0.5, 0.5])
    # Sampling a grid at its identity returns it unchanged.
    src = torch.rand(1, 3, 2, 4, dtype=torch.float64)
    same = F.grid_sample(src, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    torch.testing.assert_close(same, src)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_integer_flow_moves_blob_exactly(dtype: torch.dtype) -> None:
    """A blob moved by (+3 cols, -2 rows) lands on exactly the shifted cells.

    The object moved +3 columns and -2 rows between t+k-1 and t+k, so the backward flow
    (position at t+k-1 minus position at t+k) is d = (-3 cols, +2 rows).
    """
    h, w = 24, 24
    src = _blob(h, w, row=10, col=8)
    out = _warp_cells_torch(src, _uniform_flow_cells(h, w, d_col=-3.0, d_row=2.0), dtype)
    expected = _blob(h, w, row=8, col=11)
    np.testing.assert_allclose(out, expected, atol=1e-5 if dtype == torch.float32 else 1e-12)
    assert np.array_equal(out > 0.5, expected > 0.5)
    assert out.sum() == pytest.approx(9.0, abs=1e-4)


def test_factor_two_trap() -> None:
    """Without the 2 in ``identity + 2 * f`` the blob moves by half the flow; ours does not."""
    h, w = 32, 32
    src = _blob(h, w, row=12, col=8)
    flow_cells = _uniform_flow_cells(h, w, d_col=-4.0, d_row=0.0)
    ours = _warp_cells_torch(src, flow_cells)
    np.testing.assert_allclose(ours, _blob(h, w, row=12, col=12), atol=1e-12)

    src_t = torch.from_numpy(src)[None, None]
    flow_norm = flow_cells_to_normalised(torch.from_numpy(flow_cells))
    naive_grid = pixel_identity_grid(h, w, dtype=torch.float64) + flow_norm.permute(0, 2, 3, 1)
    naive = F.grid_sample(
        src_t, naive_grid, mode="bilinear", padding_mode="zeros", align_corners=False
    )[0, 0].numpy()
    np.testing.assert_allclose(naive, _blob(h, w, row=12, col=10), atol=1e-12)
    assert not np.allclose(naive, ours)


def test_non_square_grid_uses_each_axis_size() -> None:
    h, w = 12, 20
    src = _blob(h, w, row=4, col=6, size=2)
    out = _warp_cells_torch(src, _uniform_flow_cells(h, w, d_col=-5.0, d_row=3.0))
    np.testing.assert_allclose(out, _blob(h, w, row=1, col=11, size=2), atol=1e-12)
    # The normalisation divides columns by W and rows by H.
    flow_norm = flow_cells_to_normalised(_uniform_flow_cells(h, w, -5.0, 3.0))
    assert flow_norm[0, 0, 0, 0] == pytest.approx(-5.0 / w)
    assert flow_norm[0, 1, 0, 0] == pytest.approx(3.0 / h)
    np_out = backward_warp_numpy(src[None, None], flow_norm)[0, 0]
    np.testing.assert_allclose(np_out, out, atol=1e-12)


def test_half_cell_flow_blends_neighbours() -> None:
    src = np.zeros((1, 1, 1, 4))
    src[0, 0, 0, 2] = 1.0
    flow = flow_cells_to_normalised(_uniform_flow_cells(1, 4, d_col=0.5, d_row=0.0))
    out = backward_warp_numpy(src, flow)[0, 0, 0]
    # out(c) = src(c + 0.5): cells 1 and 2 each read half of the spike.
    np.testing.assert_allclose(out, [0.0, 0.5, 0.5, 0.0])


def test_out_of_grid_samples_read_zero() -> None:
    src = np.ones((1, 1, 6, 6))
    out = _warp_cells_torch(src[0, 0], _uniform_flow_cells(6, 6, d_col=2.0, d_row=0.0))
    np.testing.assert_allclose(out[:, :4], 1.0, atol=1e-12)
    np.testing.assert_allclose(out[:, 4:], 0.0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    rows=st.integers(-6, 6),
    cols=st.integers(-6, 6),
    seed=st.integers(0, 2**31 - 1),
)
def test_integer_flow_equals_zero_filled_shift(rows: int, cols: int, seed: int) -> None:
    """Backward flow d = (-cols, -rows) moves any grid by (rows, cols) cells."""
    grid = np.random.default_rng(seed).random((9, 11))
    flow_cells = _uniform_flow_cells(9, 11, d_col=-cols, d_row=-rows)
    expected = _shift_zero_fill(grid, rows, cols)
    np.testing.assert_allclose(_warp_cells_torch(grid, flow_cells), expected, atol=1e-12)
    flow_norm = flow_cells_to_normalised(flow_cells)
    np.testing.assert_allclose(
        backward_warp_numpy(grid[None, None], flow_norm)[0, 0], expected, atol=1e-12
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_torch_numpy_parity_random(seed: int) -> None:
    rng = np.random.default_rng(seed)
    b, c, h, w = 2, 3, 9, 13
    src = rng.random((b, c, h, w))
    flow_cells = rng.uniform(-4.0, 4.0, size=(b, 2, h, w))  # reaches outside the grid too
    flow_norm = flow_cells_to_normalised(flow_cells)
    expected = backward_warp(torch.from_numpy(src), torch.from_numpy(flow_norm)).numpy()
    np.testing.assert_allclose(backward_warp_numpy(src, flow_norm), expected, atol=1e-10)


def test_gradient_reaches_flow_and_source() -> None:
    torch.manual_seed(0)
    src = torch.rand(1, 1, 8, 8, dtype=torch.float64, requires_grad=True)
    flow = (0.05 * torch.rand(1, 2, 8, 8, dtype=torch.float64)).requires_grad_(True)
    backward_warp(src, flow).square().sum().backward()
    assert flow.grad is not None and src.grad is not None
    assert torch.isfinite(flow.grad).all()
    assert flow.grad.abs().sum() > 0
    assert src.grad.abs().sum() > 0


def test_recursive_warp_composes_steps() -> None:
    """W_{t+k} = warp(W_{t+k-1}, F_{t+k}): two steps of +2 cols then +1 row."""
    h, w = 16, 16
    y_t = torch.from_numpy(_blob(h, w, row=5, col=5))[None, None]
    flows_cells = np.concatenate(
        [_uniform_flow_cells(h, w, -2.0, 0.0), _uniform_flow_cells(h, w, 0.0, -1.0)]
    )[None]  # (1, 2, 2, H, W): step 1 moves +2 cols, step 2 moves +1 row
    flows = flow_cells_to_normalised(torch.from_numpy(flows_cells))
    out = recursive_warp(y_t, flows)
    assert out.shape == (1, 2, 1, h, w)
    np.testing.assert_allclose(out[0, 0, 0].numpy(), _blob(h, w, row=5, col=7), atol=1e-12)
    np.testing.assert_allclose(out[0, 1, 0].numpy(), _blob(h, w, row=6, col=7), atol=1e-12)


def test_flow_normalisation_round_trip() -> None:
    rng = np.random.default_rng(3)
    flow = rng.normal(size=(2, 4, 2, 6, 10))
    np.testing.assert_allclose(flow_normalised_to_cells(flow_cells_to_normalised(flow)), flow)
    flow_t = torch.from_numpy(flow)
    torch.testing.assert_close(flow_normalised_to_cells(flow_cells_to_normalised(flow_t)), flow_t)
    norm = flow_cells_to_normalised(flow_t)
    torch.testing.assert_close(norm.numpy(), flow_cells_to_normalised(flow))


@pytest.mark.parametrize(
    ("src_shape", "flow_shape", "match"),
    [
        ((1, 8, 8), (1, 2, 8, 8), "src must be"),
        ((1, 1, 8, 8), (1, 2, 8, 9), "flow_normalised must be"),
        ((1, 1, 8, 8), (1, 3, 8, 8), "flow_normalised must be"),
    ],
)
def test_bad_shapes_raise(src_shape, flow_shape, match) -> None:
    with pytest.raises(ValueError, match=match):
        backward_warp(torch.zeros(src_shape), torch.zeros(flow_shape))
    with pytest.raises(ValueError, match=match):
        backward_warp_numpy(np.zeros(src_shape), np.zeros(flow_shape))
    with pytest.raises(ValueError, match="channel 0 along columns"):
        flow_cells_to_normalised(np.zeros((3, 8, 8)))


def test_bfloat16_inputs_are_warped_in_float32() -> None:
    """On a 240-cell grid a bfloat16 sampling grid would be off by up to a cell."""
    h = w = 240
    src = _blob(h, w, row=100, col=200, size=6)
    flow = flow_cells_to_normalised(torch.from_numpy(_uniform_flow_cells(h, w, -7.0, 3.0)))
    out = backward_warp(torch.from_numpy(src)[None, None].bfloat16(), flow.bfloat16())
    assert out.dtype == torch.float32
    expected = _blob(h, w, row=97, col=207, size=6)
    # The flow itself is rounded to bfloat16 (-7/240 to 8 bits): within 0.05 cell.
    assert np.array_equal(out[0, 0].numpy() > 0.5, expected > 0.5)
