"""Backward warping of BEV grids by flow (CONVENTIONS.md §5), in torch and in plain numpy.

Flow semantics, written down once:

* Vector fields have channel 0 along columns (image right) and channel 1 along rows
  (image down), the order of ``torch.nn.functional.grid_sample``.
* The backward flow of step t+k at cell p is ``F_{t+k}(p) = position at t+k-1 minus
  position at t+k`` of whatever occupies p at t+k, in cells of the grid: it points from
  where a thing *is* back to where it *was*.
* Warping therefore pulls: ``W_{t+k}(p) = W_{t+k-1}(p + d(p))`` with ``d = F_{t+k}(p)``.
  A vehicle that moved 3 cells to the right has ``d = (-3, 0)`` on its new cells, and the
  warp copies its old cells onto them.
* Model flow is normalised by the grid size: ``f = (d_col / W, d_row / H)``. In the
  normalised [-1, 1] coordinates of ``grid_sample`` one cell spans ``2 / W`` (resp.
  ``2 / H``), hence the factor 2 in ``identity + 2 * f`` (leaving it out moves things by
  half the flow: the usual silent bug).

The torch functions are the implementation the model trains through; ``backward_warp_numpy``
is a torch-free twin (bilinear, zero padding, same pixel-centre convention) for tests and
for the data pipeline, which never imports torch. torch is imported lazily so that
importing this module for the numpy twin does not pull it in.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeVar

import numpy as np

if TYPE_CHECKING:
    import torch

ArrayT = TypeVar("ArrayT", "np.ndarray", "torch.Tensor")


def pixel_identity_grid(
    height: int,
    width: int,
    device: torch.device | str | None = None,
    dtype: torch.dtype | None = None,
) -> torch.Tensor:
    """The ``align_corners=False`` sampling grid that maps every cell onto itself.

    Args:
        height: H, number of grid rows.
        width: W, number of grid columns.
        device: torch device of the result (default CPU).
        dtype: floating dtype of the result (default float32).

    Returns:
        (1, H, W, 2) tensor; ``[0, r, c] = ((2c + 1) / W - 1, (2r + 1) / H - 1)``, the
        normalised (x = column, y = row) coordinates of the centre of cell (r, c).
    """
    import torch

    if height < 1 or width < 1:
        raise ValueError(f"height and width must be >= 1, got height={height}, width={width}")
    dtype = torch.float32 if dtype is None else dtype
    cols = (2.0 * torch.arange(width, device=device, dtype=dtype) + 1.0) / width - 1.0
    rows = (2.0 * torch.arange(height, device=device, dtype=dtype) + 1.0) / height - 1.0
    grid_rows, grid_cols = torch.meshgrid(rows, cols, indexing="ij")
    return torch.stack((grid_cols, grid_rows), dim=-1).unsqueeze(0)


def backward_warp(src: torch.Tensor, flow_normalised: torch.Tensor) -> torch.Tensor:
    """Pull ``src`` along a backward flow: ``out(p) = src(p + d(p))``, bilinear, zero padding.

    Args:
        src: (B, C, H, W) floating tensor, the grid at t+k-1.
        flow_normalised: (B, 2, H, W) tensor of the same dtype, the backward flow of step
            t+k normalised by the grid size, ``(d_col / W, d_row / H)``; grid axes
            (col, row); ``d`` = position at t+k-1 minus position at t+k.

    Returns:
        (B, C, H, W) tensor, the grid at t+k, in the promoted dtype of the inputs and at
        least float32 (bfloat16 inputs give float32). Samples falling outside the grid
        read 0. Differentiable with respect to both ``src`` and ``flow_normalised``.
    """
    import torch
    import torch.nn.functional as F

    if src.ndim != 4:
        raise ValueError(f"src must be (B, C, H, W), got shape {tuple(src.shape)}")
    b, _, h, w = src.shape
    if tuple(flow_normalised.shape) != (b, 2, h, w):
        raise ValueError(
            f"flow_normalised must be (B, 2, H, W) = {(b, 2, h, w)} to match src, "
            f"got shape {tuple(flow_normalised.shape)}"
        )
    # Sampling coordinates need at least float32: in bfloat16 a normalised coordinate is
    # only good to 1/128, about a cell on a 240-cell grid.
    dtype = torch.promote_types(
        torch.promote_types(src.dtype, flow_normalised.dtype), torch.float32
    )
    identity = pixel_identity_grid(h, w, device=src.device, dtype=dtype)
    grid = identity + 2.0 * flow_normalised.to(dtype).permute(0, 2, 3, 1)
    return F.grid_sample(
        src.to(dtype), grid, mode="bilinear", padding_mode="zeros", align_corners=False
    )


def recursive_warp(y_t: torch.Tensor, flows_normalised: torch.Tensor) -> torch.Tensor:
    """The paper's warped sequence: ``W_t = Y_t``, ``W_{t+k} = warp(W_{t+k-1}, F_{t+k})``.

    Args:
        y_t: (B, C, H, W) grid at the present step t (the paper uses C = 1, Y_hat_t).
        flows_normalised: (B, P, 2, H, W) normalised backward flows of t+1..t+P, grid axes
            (col, row), each ``position at t+k-1 minus position at t+k``.

    Returns:
        (B, P, C, H, W): W_{t+1}..W_{t+P}. W_t itself is not included.
    """
    import torch

    if flows_normalised.ndim != 5 or flows_normalised.shape[2] != 2:
        raise ValueError(
            f"flows_normalised must be (B, P, 2, H, W), got shape {tuple(flows_normalised.shape)}"
        )
    warped = []
    current = y_t
    for k in range(flows_normalised.shape[1]):
        current = backward_warp(current, flows_normalised[:, k])
        warped.append(current)
    return torch.stack(warped, dim=1)


def flow_cells_to_normalised(flow_cells: ArrayT) -> ArrayT:
    """Cells -> normalised flow: ``(d_col / W, d_row / H)``, W and H from the last two axes.

    Args:
        flow_cells: (..., 2, H, W) numpy array or torch tensor, cells of the grid, grid axes
            (col, row).

    Returns:
        The same shape and type, dimensionless (one grid width = 1).
    """
    return _scale_flow(flow_cells, inverse=True)


def flow_normalised_to_cells(flow_normalised: ArrayT) -> ArrayT:
    """Normalised -> cells flow: ``(f_col * W, f_row * H)``, the inverse of
    :func:`flow_cells_to_normalised`.

    Args:
        flow_normalised: (..., 2, H, W) numpy array or torch tensor, grid axes (col, row).

    Returns:
        The same shape and type, in cells of the grid.
    """
    return _scale_flow(flow_normalised, inverse=False)


def _scale_flow(flow: ArrayT, *, inverse: bool) -> ArrayT:
    if flow.ndim < 3 or flow.shape[-3] != 2:
        raise ValueError(
            f"flow must be (..., 2, H, W) with channel 0 along columns, got shape "
            f"{tuple(flow.shape)}"
        )
    height, width = flow.shape[-2], flow.shape[-1]
    if isinstance(flow, np.ndarray):
        scale = np.array([width, height], dtype=np.float64).reshape(2, 1, 1)
        out = flow / scale if inverse else flow * scale
        return out.astype(np.result_type(flow.dtype, np.float32), copy=False)
    import torch

    scale_t = torch.tensor([width, height], dtype=flow.dtype, device=flow.device).view(2, 1, 1)
    return flow / scale_t if inverse else flow * scale_t


def backward_warp_numpy(src: np.ndarray, flow_normalised: np.ndarray) -> np.ndarray:
    """Plain-numpy twin of :func:`backward_warp` (bilinear, zero padding, pixel centres).

    Args:
        src: (B, C, H, W) float array, the grid at t+k-1.
        flow_normalised: (B, 2, H, W) float array, normalised backward flow of step t+k,
            ``(d_col / W, d_row / H)``, grid axes (col, row).

    Returns:
        (B, C, H, W) float64 array: ``out[b, :, r, c] = src[b, :, r + d_row, c + d_col]``,
        bilinearly interpolated; each of the four taps outside the grid contributes 0,
        exactly as ``grid_sample(padding_mode="zeros", align_corners=False)``.
    """
    src = np.asarray(src, dtype=np.float64)
    flow = np.asarray(flow_normalised, dtype=np.float64)
    if src.ndim != 4:
        raise ValueError(f"src must be (B, C, H, W), got shape {src.shape}")
    b, c, h, w = src.shape
    if flow.shape != (b, 2, h, w):
        raise ValueError(
            f"flow_normalised must be (B, 2, H, W) = {(b, 2, h, w)} to match src, "
            f"got shape {flow.shape}"
        )
    # Same arithmetic as grid_sample: normalised sample coordinate, then unnormalise.
    x_norm = (2.0 * np.arange(w) + 1.0) / w - 1.0 + 2.0 * flow[:, 0]
    y_norm = (2.0 * np.arange(h)[:, None] + 1.0) / h - 1.0 + 2.0 * flow[:, 1]
    x = (((x_norm + 1.0) * w - 1.0) / 2.0).reshape(b, h * w)  # column coordinate
    y = (((y_norm + 1.0) * h - 1.0) / 2.0).reshape(b, h * w)  # row coordinate
    x0 = np.floor(x)
    y0 = np.floor(y)
    wx1 = x - x0
    wy1 = y - y0
    x0i = x0.astype(np.int64)
    y0i = y0.astype(np.int64)
    src_flat = src.reshape(b, c, h * w)
    out = np.zeros((b, c, h * w), dtype=np.float64)
    for dy, wy in ((0, 1.0 - wy1), (1, wy1)):
        yi = y0i + dy
        row_inside = (yi >= 0) & (yi < h)
        row_offset = np.clip(yi, 0, h - 1) * w
        for dx, wx in ((0, 1.0 - wx1), (1, wx1)):
            xi = x0i + dx
            inside = row_inside & (xi >= 0) & (xi < w)
            flat = row_offset + np.clip(xi, 0, w - 1)  # (B, H*W) source cell of this tap
            weight = np.where(inside, wx * wy, 0.0)
            tap = np.take_along_axis(src_flat, np.broadcast_to(flat[:, None, :], out.shape), 2)
            out += tap * weight[:, None, :]
    return out.reshape(b, c, h, w)
