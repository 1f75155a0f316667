"""The CVAE's present and future diagonal Gaussians (FIERY's DistributionModule) and their KL."""

from __future__ import annotations

import torch
from torch import nn

from predictor.model.layers import ConvBlock


class DistributionModule(nn.Module):
    """Features -> spatially pooled diagonal Gaussian (mu, log sigma), log sigma clamped.

    Args:
        in_channels: channels of the input features.
        mid_channels: channels of the two stride-2 convolutions before pooling.
        latent_dim: L, dimensions of the Gaussian.
        min_log_sigma, max_log_sigma: clamp of log sigma (FIERY: -5, 5).
        groups: GroupNorm groups.
    """

    def __init__(
        self,
        in_channels: int,
        mid_channels: int,
        latent_dim: int,
        *,
        min_log_sigma: float,
        max_log_sigma: float,
        groups: int = 8,
    ):
        super().__init__()
        self.latent_dim = latent_dim
        self.min_log_sigma = min_log_sigma
        self.max_log_sigma = max_log_sigma
        self.encoder = nn.Sequential(
            ConvBlock(in_channels, mid_channels, stride=2, groups=groups),
            ConvBlock(mid_channels, mid_channels, stride=2, groups=groups),
        )
        self.head = nn.Sequential(
            nn.AdaptiveAvgPool2d(1), nn.Conv2d(mid_channels, 2 * latent_dim, kernel_size=1)
        )

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, C, h, w) -> mu (B, L), log_sigma (B, L) clamped to [min, max]."""
        out = self.head(self.encoder(features)).flatten(1)
        mu, log_sigma = out[:, : self.latent_dim], out[:, self.latent_dim :]
        return mu, torch.clamp(log_sigma, self.min_log_sigma, self.max_log_sigma)


def kl_diagonal_gaussians(
    mu_q: torch.Tensor, log_sigma_q: torch.Tensor, mu_p: torch.Tensor, log_sigma_p: torch.Tensor
) -> torch.Tensor:
    """KL(q || p) per latent dimension for diagonal Gaussians (FIERY's formula).

    ``log sp - log sq - 1/2 + (sq^2 + (mq - mp)^2) / (2 sp^2)``; it is exactly 0 in floating
    point when q and p are the same tensors (v / (2 v) is exactly 1/2).

    Args:
        mu_q, log_sigma_q: (B, L) the future distribution q (sees the future GT).
        mu_p, log_sigma_p: (B, L) the present distribution p.

    Returns:
        (B, L) float32, nats.
    """
    mu_q, log_sigma_q = mu_q.float(), log_sigma_q.float()
    mu_p, log_sigma_p = mu_p.float(), log_sigma_p.float()
    var_q = torch.exp(2.0 * log_sigma_q)
    var_p = torch.exp(2.0 * log_sigma_p)
    return log_sigma_p - log_sigma_q - 0.5 + (var_q + (mu_q - mu_p) ** 2) / (2.0 * var_p)
