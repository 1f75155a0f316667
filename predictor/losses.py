"""The paper's training loss (§III-E): weighted BCE on Y_t, Y_{t+1..t+P}, W_{t+1..t+P},
L1 on normalised flow over GT vehicle cells with valid flow, KL(future || present).

Every term is computed in float32 (also under bf16 autocast). A term whose output the model
does not produce (flow in semantics-only mode, Y in flow-only mode, the present grid and
the KL of PredRNN) is exactly 0 and is reported as such.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from predictor.config import LossConfig
from predictor.data.batch import WindowBatch
from predictor.model.distribution import kl_diagonal_gaussians
from predictor.model.outputs import ModelOutput
from predictor.warp import flow_cells_to_normalised


@dataclass
class LossTerms:
    """Loss terms of one batch (0-d float32 tensors, unweighted) and the weighted total.

    Attributes:
        present_bce, future_bce, warped_bce: mean weighted BCE of Y_t, Y_{t+1..}, W_{t+1..}.
        flow_l1: mean |f_hat - f| over GT vehicle cells with valid flow, both channels,
            normalised units (one grid width = 1).
        kl: KL(future || present) summed over latent dims, mean over the batch.
        kl_per_dim: (L,) the KL of each latent dim, mean over the batch (for logging), or
            None when the model has no latent.
        total: the weighted sum that is minimised.
    """

    present_bce: torch.Tensor
    future_bce: torch.Tensor
    warped_bce: torch.Tensor
    flow_l1: torch.Tensor
    kl: torch.Tensor
    kl_per_dim: torch.Tensor | None
    total: torch.Tensor

    def scalars(self) -> dict[str, float]:
        """The terms as Python floats, for logging."""
        names = ("present_bce", "future_bce", "warped_bce", "flow_l1", "kl", "total")
        return {n: float(getattr(self, n).detach()) for n in names}


def weighted_bce_with_logits(
    logits: torch.Tensor, target: torch.Tensor, pos_weight: float
) -> torch.Tensor:
    """Mean BCE with a positive-class weight, from logits (numerically stable)."""
    weight = torch.tensor(pos_weight, dtype=torch.float32, device=logits.device)
    return F.binary_cross_entropy_with_logits(logits.float(), target, pos_weight=weight)


def weighted_bce_on_probs(
    probs: torch.Tensor, target: torch.Tensor, pos_weight: float, eps: float
) -> torch.Tensor:
    """Mean BCE with a positive-class weight, from probabilities clamped to [eps, 1 - eps].

    Same value as :func:`weighted_bce_with_logits` on ``logit(probs)``; used for the warped
    grids, which are probabilities (a warp of sigmoid(Y_t)), not logits.
    """
    p = probs.float().clamp(eps, 1.0 - eps)
    loss = -(pos_weight * target * torch.log(p) + (1.0 - target) * torch.log1p(-p))
    return loss.mean()


def compute_losses(output: ModelOutput, batch: WindowBatch, config: LossConfig) -> LossTerms:
    """The loss terms of a model output against its batch.

    Args:
        output: the model's output for ``batch`` (trained with ``latent="future"`` so that
            both Gaussians are present).
        batch: vehicle (B, 1+P, H, W), flow (B, P, 2, H, W) cells, flow_valid (B, P, H, W).
        config: weights and target threshold.

    Returns:
        :class:`LossTerms`.
    """
    device = batch.vehicle.device
    zero = torch.zeros((), dtype=torch.float32, device=device)
    target = (batch.vehicle >= config.target_threshold).float()  # (B, 1+P, H, W)
    present_t = target[:, :1]
    future_t = target[:, 1:].unsqueeze(2)  # (B, P, 1, H, W)

    present_bce = zero
    if output.present_logits is not None:
        present_bce = weighted_bce_with_logits(output.present_logits, present_t, config.pos_weight)
    future_bce = zero
    if output.future_logits is not None:
        future_bce = weighted_bce_with_logits(output.future_logits, future_t, config.pos_weight)
    warped_bce = zero
    if output.warped is not None:
        warped_bce = weighted_bce_on_probs(
            output.warped, future_t, config.pos_weight, config.warped_eps
        )
    flow_l1 = zero
    if output.flow is not None:
        mask = (target[:, 1:] > 0) & batch.flow_valid  # (B, P, H, W)
        gt = flow_cells_to_normalised(batch.flow.float())
        err = (output.flow.float() - gt).abs().sum(dim=2)  # (B, P, H, W), both channels
        count = mask.sum()
        flow_l1 = torch.where(count > 0, (err * mask).sum() / (2.0 * count.clamp(min=1)), zero)
    kl = zero
    kl_per_dim = None
    if (
        output.future_mu is not None
        and output.future_log_sigma is not None
        and output.present_mu is not None
        and output.present_log_sigma is not None
    ):
        kl_bl = kl_diagonal_gaussians(
            output.future_mu, output.future_log_sigma, output.present_mu, output.present_log_sigma
        )
        kl_per_dim = kl_bl.mean(dim=0)
        kl = kl_bl.sum(dim=1).mean()
    total = (
        config.present_weight * present_bce
        + config.future_weight * future_bce
        + config.warped_weight * warped_bce
        + config.flow_weight * flow_l1
        + config.kl_weight * kl
    )
    return LossTerms(
        present_bce=present_bce,
        future_bce=future_bce,
        warped_bce=warped_bce,
        flow_l1=flow_l1,
        kl=kl,
        kl_per_dim=kl_per_dim,
        total=total,
    )
