"""Splat: the cumsum trick agrees with index_add_ and with autograd through the cumsum, its
own backward passes gradcheck, and a point lands in the cell CONVENTIONS.md §2 gives."""

from __future__ import annotations

import pytest
import torch

from dogm_pipeline.semantics.camera.config import BevConfig
from dogm_pipeline.semantics.camera.splat import (
    QuickCumsum,
    cell_ranks,
    cumsum_pool_reference,
    splat,
    splat_cumsum,
    splat_index_add,
)

BEV = BevConfig(cells=20, resolution_m=1.0, encoder="tiny", encoder_channels=(4, 8))


def _points(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    points = (torch.rand(2, n, 3, generator=g) - 0.5) * torch.tensor([26.0, 26.0, 30.0])
    feats = torch.randn(2, n, 5, generator=g, dtype=torch.float64)
    return points, feats


def test_cumsum_and_index_add_give_the_same_sums() -> None:
    points, feats = _points(3000, seed=1)
    a = splat(points, feats, BEV, "cumsum")
    b = splat(points, feats, BEV, "index_add")
    assert a.shape == (2, 5, 20, 20)
    torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-4)
    # a direct sum over the points of one cell
    ranks, inside = cell_ranks(points, BEV)
    flat = feats.reshape(-1, 5).float()
    r = int(ranks[inside][0])
    want = flat[(ranks == r) & inside].sum(0)
    bb, rest = divmod(r, BEV.cells**2)
    torch.testing.assert_close(a[bb, :, rest // BEV.cells, rest % BEV.cells], want)
    # points outside the grid or the height band are dropped, not clipped onto the border
    assert a.sum() == pytest.approx(float(flat[inside].sum()), rel=1e-4)
    assert not inside.all()


def test_custom_backward_matches_autograd_and_passes_gradcheck() -> None:
    g = torch.Generator().manual_seed(2)
    ranks = torch.sort(torch.randint(0, 12, (40,), generator=g)).values
    feats = torch.randn(40, 3, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda f: QuickCumsum.apply(f, ranks)[0], (feats,))
    out, kept = QuickCumsum.apply(feats, ranks)
    ref, ref_kept = cumsum_pool_reference(feats, ranks)
    torch.testing.assert_close(out, ref)
    assert torch.equal(kept, ref_kept) and torch.equal(kept, torch.unique(ranks))
    w = torch.randn_like(out)
    (grad,) = torch.autograd.grad((out * w).sum(), feats)
    (ref_grad,) = torch.autograd.grad((ref * w).sum(), feats)
    torch.testing.assert_close(grad, ref_grad)
    # the splats' gradients agree too (every point gets its cell's gradient)
    r = torch.randint(0, 30, (200,), generator=g)
    f1 = torch.randn(200, 4, generator=g, dtype=torch.float64, requires_grad=True)
    f2 = f1.detach().clone().requires_grad_(True)
    w = torch.randn(30, 4, generator=g, dtype=torch.float64)
    (splat_cumsum(f1, r, 30) * w).sum().backward()
    (splat_index_add(f2, r, 30) * w).sum().backward()
    torch.testing.assert_close(f1.grad, f2.grad)
    torch.testing.assert_close(f1.grad, w[r])


def test_a_point_lands_rows_back_columns_right() -> None:
    """Cell (r, c) has its centre at x = L/2 - (r + 0.5) res, y = L/2 - (c + 0.5) res."""
    ahead_left = torch.tensor([[[8.5, 3.5, 0.0], [-4.5, -6.5, 1.0], [30.0, 0.0, 0.0]]])
    ranks, inside = cell_ranks(ahead_left, BEV)
    assert inside.tolist() == [True, True, False]
    rows, cols = (ranks[:2] // BEV.cells).tolist(), (ranks[:2] % BEV.cells).tolist()
    # 8.5 m ahead, 3.5 m left: row 10 - 8.5 - 0.5 = 1, col 10 - 3.5 - 0.5 = 6
    assert (rows[0], cols[0]) == (1, 6)
    # 4.5 m behind, 6.5 m right: row 14, col 16
    assert (rows[1], cols[1]) == (14, 16)
