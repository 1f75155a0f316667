"""Splat: sum-pool frustum features into BEV pillars (one height bin).

Two implementations of the same sums:

- :func:`splat_cumsum`: LSS's cumsum trick. Points are sorted by cell, the features summed
  cumulatively, the last point of each run of equal cells kept and neighbours differenced.
  :class:`QuickCumsum` gives it its own backward (every point's gradient is the gradient of
  its cell), which LSS found 1.5x faster than autograd through the cumsum.
- :func:`splat_index_add`: ``Tensor.index_add_`` into the flat grid, no sort.

Cells follow CONVENTIONS.md §2: ``row = floor((L/2 - x) / res)``, ``col = floor((L/2 - y) /
res)``, row 0 at the front, column 0 at the left.
"""

from __future__ import annotations

from typing import Any

import torch

from dogm_pipeline.semantics.camera.config import BevConfig, SplatMethod


def cell_ranks(points: torch.Tensor, bev: BevConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Flat BEV cell of every point and which points fall in the grid.

    Args:
        points: (B, P, 3) float x, y, z in metres, flat ego frame.
        bev: the grid.

    Returns:
        (B * P,) int64 rank ``b * cells**2 + row * cells + col`` and (B * P,) bool inside.
    """
    b, p, _ = points.shape
    half = 0.5 * bev.length_m
    pts = points.reshape(b * p, 3)
    row = torch.floor((half - pts[:, 0]) / bev.resolution_m).long()
    col = torch.floor((half - pts[:, 1]) / bev.resolution_m).long()
    inside = (
        (row >= 0)
        & (row < bev.cells)
        & (col >= 0)
        & (col < bev.cells)
        & (pts[:, 2] >= bev.z_min_m)
        & (pts[:, 2] < bev.z_max_m)
    )
    batch = torch.arange(b, device=points.device).repeat_interleave(p)
    return batch * bev.cells**2 + row * bev.cells + col, inside


def cumsum_pool_reference(
    feats: torch.Tensor, ranks: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The cumsum trick with autograd through it: (M, C) sums of the M distinct sorted
    ranks and those ranks. ``ranks`` (P,) must be sorted; ``feats`` is (P, C)."""
    x = feats.cumsum(0)
    kept = torch.ones(ranks.shape[0], device=ranks.device, dtype=torch.bool)
    kept[:-1] = ranks[1:] != ranks[:-1]
    x, ranks = x[kept], ranks[kept]
    return torch.cat([x[:1], x[1:] - x[:-1]]), ranks


class QuickCumsum(torch.autograd.Function):
    """:func:`cumsum_pool_reference` with its own backward."""

    @staticmethod
    def forward(ctx: Any, feats: torch.Tensor, ranks: torch.Tensor) -> Any:
        x = feats.cumsum(0)
        kept = torch.ones(ranks.shape[0], device=ranks.device, dtype=torch.bool)
        kept[:-1] = ranks[1:] != ranks[:-1]
        x, ranks = x[kept], ranks[kept]
        x = torch.cat([x[:1], x[1:] - x[:-1]])
        # the run (output row) of every point: runs end at the kept points
        back = torch.cumsum(kept, 0)
        back[kept] -= 1
        ctx.save_for_backward(back)
        ctx.mark_non_differentiable(ranks)
        return x, ranks

    @staticmethod
    def backward(ctx: Any, grad_x: torch.Tensor, grad_ranks: Any) -> Any:
        (back,) = ctx.saved_tensors
        return grad_x[back], None


def splat_cumsum(feats: torch.Tensor, ranks: torch.Tensor, num_cells: int) -> torch.Tensor:
    """(num_cells, C) sums of ``feats`` (P, C) per rank (P,) int64, via :class:`QuickCumsum`."""
    order = ranks.argsort()
    pooled, kept = QuickCumsum.apply(feats[order], ranks[order])
    out = feats.new_zeros(num_cells, feats.shape[1])
    out[kept] = pooled
    return out


def splat_index_add(feats: torch.Tensor, ranks: torch.Tensor, num_cells: int) -> torch.Tensor:
    """(num_cells, C) sums of ``feats`` (P, C) per rank (P,) int64, via ``index_add_``."""
    out = feats.new_zeros(num_cells, feats.shape[1])
    return out.index_add(0, ranks, feats)


def splat(
    points: torch.Tensor, feats: torch.Tensor, bev: BevConfig, method: SplatMethod
) -> torch.Tensor:
    """Sum-pool point features into the BEV grid.

    Args:
        points: (B, P, 3) x, y, z metres, flat ego frame.
        feats: (B, P, C) features.
        bev: the grid.
        method: ``cumsum`` or ``index_add``.

    Returns:
        (B, C, cells, cells) float32, rows back, columns right.
    """
    b, p, c = feats.shape
    ranks, inside = cell_ranks(points, bev)
    flat = feats.reshape(b * p, c).float()[inside]
    ranks = ranks[inside]
    pool = splat_cumsum if method == "cumsum" else splat_index_add
    grid = pool(flat, ranks, b * bev.cells**2)
    return grid.reshape(b, bev.cells, bev.cells, c).permute(0, 3, 1, 2).contiguous()
