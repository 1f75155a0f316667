"""The paper's loss: weighted BCE terms, masked flow L1, KL(future || present)."""

from __future__ import annotations

import math

import pytest
import torch

from predictor.config import LossConfig
from predictor.data.batch import WindowBatch
from predictor.losses import compute_losses, weighted_bce_on_probs, weighted_bce_with_logits
from predictor.model.distribution import kl_diagonal_gaussians
from predictor.model.outputs import ModelOutput

torch.set_num_threads(1)


def _batch(b=2, p=4, h=6, w=6, seed=0) -> WindowBatch:
    g = torch.Generator().manual_seed(seed)
    vehicle = (torch.rand(b, 1 + p, h, w, generator=g) > 0.7).float()
    return WindowBatch(
        inputs=torch.rand(b, 3, 6, h, w, generator=g),
        vehicle=vehicle,
        flow=torch.randn(b, p, 2, h, w, generator=g) * 3,
        flow_valid=torch.rand(b, p, h, w, generator=g) > 0.3,
        instance=torch.zeros(b, 1 + p, h, w, dtype=torch.int64),
        instance_dynamic=torch.zeros(b, 1, dtype=torch.bool),
        index=torch.arange(b),
    )


def test_kl_is_exactly_zero_for_equal_distributions():
    g = torch.Generator().manual_seed(1)
    mu = torch.randn(5, 32, generator=g) * 3
    log_sigma = (torch.rand(5, 32, generator=g) * 10 - 5).clamp(-5, 5)
    kl = kl_diagonal_gaussians(mu, log_sigma, mu.clone(), log_sigma.clone())
    assert torch.count_nonzero(kl) == 0


def test_kl_matches_torch_distributions():
    g = torch.Generator().manual_seed(2)
    mq, lq, mp, lp = (torch.randn(4, 8, generator=g) for _ in range(4))
    q = torch.distributions.Normal(mq, lq.exp())
    p = torch.distributions.Normal(mp, lp.exp())
    expected = torch.distributions.kl_divergence(q, p)
    torch.testing.assert_close(kl_diagonal_gaussians(mq, lq, mp, lp), expected)
    assert (kl_diagonal_gaussians(mq, lq, mp, lp) >= -1e-6).all()


def test_weighted_bce_by_hand():
    logits = torch.tensor([0.0, 2.0, -1.0])
    target = torch.tensor([1.0, 0.0, 1.0])
    sp = lambda x: math.log1p(math.exp(-x))  # -log(sigmoid(x))  # noqa: E731
    expected = (5 * sp(0.0) + (2.0 + sp(2.0)) + 5 * sp(-1.0)) / 3
    assert weighted_bce_with_logits(logits, target, 5.0).item() == pytest.approx(expected, rel=1e-6)
    # The probability form agrees with the logit form.
    probs = torch.sigmoid(logits)
    assert weighted_bce_on_probs(probs, target, 5.0, 1e-7).item() == pytest.approx(
        expected, rel=1e-5
    )


def test_terms_and_weights():
    batch = _batch()
    b, p, h, w = 2, 4, 6, 6
    g = torch.Generator().manual_seed(5)
    out = ModelOutput(
        present_logits=torch.randn(b, 1, h, w, generator=g),
        present_probs=torch.rand(b, 1, h, w, generator=g),
        future_logits=torch.randn(b, p, 1, h, w, generator=g),
        flow=torch.randn(b, p, 2, h, w, generator=g) * 0.01,
        warped=torch.rand(b, p, 1, h, w, generator=g),
        present_mu=torch.randn(b, 8, generator=g),
        present_log_sigma=torch.randn(b, 8, generator=g),
        future_mu=torch.randn(b, 8, generator=g),
        future_log_sigma=torch.randn(b, 8, generator=g),
    )
    cfg = LossConfig()
    terms = compute_losses(out, batch, cfg)
    target = batch.vehicle
    assert terms.present_bce.item() == pytest.approx(
        weighted_bce_with_logits(out.present_logits, target[:, :1], 5.0).item()
    )
    # Flow L1 over GT vehicle cells with valid flow, normalised by the grid size.
    mask = (target[:, 1:] >= 0.5) & batch.flow_valid
    scale = torch.tensor([w, h], dtype=torch.float32).view(1, 1, 2, 1, 1)
    err = (out.flow - batch.flow / scale).abs()
    expected_flow = err.permute(0, 1, 3, 4, 2)[mask].mean()
    assert terms.flow_l1.item() == pytest.approx(expected_flow.item(), rel=1e-5)
    expected_total = (
        terms.present_bce
        + terms.future_bce
        + terms.warped_bce
        + 0.05 * terms.flow_l1
        + 0.005 * terms.kl
    )
    assert terms.total.item() == pytest.approx(expected_total.item(), rel=1e-6)
    assert terms.kl_per_dim.shape == (8,)
    assert terms.kl.item() == pytest.approx(terms.kl_per_dim.sum().item(), rel=1e-5)


def test_flow_error_outside_the_mask_is_ignored():
    batch = _batch()
    b, h, w = 2, 6, 6
    mask = (batch.vehicle[:, 1:] >= 0.5) & batch.flow_valid
    gt = batch.flow / torch.tensor([w, h], dtype=torch.float32).view(1, 1, 2, 1, 1)
    wild = gt + 100.0 * (~mask).unsqueeze(2)
    out = ModelOutput(
        present_logits=None,
        present_probs=torch.zeros(b, 1, h, w),
        future_logits=None,
        flow=wild,
        warped=None,
    )
    terms = compute_losses(out, batch, LossConfig())
    assert terms.flow_l1.item() == pytest.approx(0.0, abs=1e-7)
    # Terms of absent outputs are exactly zero.
    assert terms.present_bce.item() == terms.future_bce.item() == terms.warped_bce.item() == 0
    assert terms.kl.item() == 0 and terms.kl_per_dim is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"pos_weight": 0.0}, "pos_weight"), ({"kl_weight": -1.0}, "kl_weight")],
)
def test_loss_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LossConfig(**kwargs)
