"""The flow-guided predictor of Asghar et al. (paper §III-D).

Per-frame spatial encoder -> ConvLSTM stack over t-2..t -> present/future Gaussians ->
ConvGRU decoder (``gru_units_per_step`` units, unrolled over t+1..t+P, each unit fed the
broadcast latent sample) -> two heads: the present grid Y_t, and per future step the grid
Y_{t+k} and/or the normalised backward flow F_{t+k} (one upsampling branch each). The
warped grids W are the recursive backward warp of sigmoid(Y_t) by F (CONVENTIONS.md §5,
:func:`predictor.warp.recursive_warp`).

The heads upsample with skip connections from the encoder features of frame t, so the
input grid must be divisible by ``2 ** len(encoder_channels)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from predictor.config import FlowGuidedConfig
from predictor.model.distribution import DistributionModule
from predictor.model.layers import ConvBlock, ConvGRUCell, ConvLSTM
from predictor.model.outputs import LATENT_MODES, LatentMode, ModelOutput, select_channels
from predictor.warp import flow_cells_to_normalised, recursive_warp


def _upsample(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear resize of (N, C, h, w) to ``size`` (identity when already that size)."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


@dataclass
class Encoding:
    """What the network knows before it draws a latent sample.

    Attributes:
        state: (B, hidden, H/D, W/D) top ConvLSTM state after frame t.
        skips: encoder features of frame t, fine to coarse: the input frame (B, C, H, W),
            then (B, widths[i], H/2^(i+1), W/2^(i+1)).
        present_mu, present_log_sigma: (B, L) present Gaussian.
        present_logits: (B, 1, H, W) logits of Y_hat_t.
    """

    state: torch.Tensor
    skips: list[torch.Tensor]
    present_mu: torch.Tensor
    present_log_sigma: torch.Tensor
    present_logits: torch.Tensor


class FrameEncoder(nn.Module):
    """Per-frame encoder: stride-2 stages; returns the features of every scale.

    Args:
        in_channels: input channels C.
        widths: channels of each stage (stage s has stride 2**(s+1)).
        groups: GroupNorm groups.
    """

    def __init__(self, in_channels: int, widths: tuple[int, ...], groups: int):
        super().__init__()
        stages = []
        prev = in_channels
        for w in widths:
            stages.append(
                nn.Sequential(
                    ConvBlock(prev, w, stride=2, groups=groups),
                    ConvBlock(w, w, groups=groups),
                )
            )
            prev = w
        self.stages = nn.ModuleList(stages)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(N, C, H, W) -> [(N, widths[0], H/2, W/2), ..., (N, widths[-1], H/D, W/D)]."""
        feats = []
        for stage in self.stages:
            x = stage(x)
            feats.append(x)
        return feats


class UpsamplingHead(nn.Module):
    """Feature grid -> full-resolution output with skip connections (a small U-Net decoder).

    Args:
        in_channels: channels of the (N, in, H/D, W/D) input.
        skip_channels: channels of the skips from fine to coarse, the first at full
            resolution (the raw input frame), then H/2, ..., H/(D/2).
        out_channels: output channels.
        groups: GroupNorm groups.
    """

    def __init__(
        self, in_channels: int, skip_channels: tuple[int, ...], out_channels: int, groups: int
    ):
        super().__init__()
        blocks = []
        prev = in_channels
        # Coarse to fine: the last skip is the coarsest.
        for i in reversed(range(len(skip_channels))):
            skip = skip_channels[i]
            if i > 0:
                width = max(8, skip)
            else:  # full resolution: half the width of the next-coarser scale
                width = max(8, skip_channels[1] // 2) if len(skip_channels) > 1 else 8
            blocks.append(
                nn.Sequential(
                    ConvBlock(prev + skip, width, groups=groups),
                    ConvBlock(width, width, groups=groups),
                )
            )
            prev = width
        self.blocks = nn.ModuleList(blocks)
        self.out = nn.Conv2d(prev, out_channels, kernel_size=1)

    def forward(self, x: torch.Tensor, skips: list[torch.Tensor]) -> torch.Tensor:
        """x (N, in, h, w), skips fine-to-coarse -> (N, out, H, W)."""
        for block, skip in zip(self.blocks, reversed(skips), strict=True):
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = block(torch.cat([x, skip], dim=1))
        return self.out(x)


def future_gt_tensor(
    vehicle: torch.Tensor, flow_cells: torch.Tensor, flow_valid: torch.Tensor
) -> torch.Tensor:
    """The future ground truth seen by the future distribution.

    Args:
        vehicle: (B, 1 + P, H, W) float32 coverage at t..t+P.
        flow_cells: (B, P, 2, H, W) float32 backward flow in cells, grid axes (col, row).
        flow_valid: (B, P, H, W) bool.

    Returns:
        (B, 3P, H, W) float32: Y_{t+1..t+P}, then the normalised flow (zero where invalid)
        as P pairs (col, row).
    """
    flow = flow_cells_to_normalised(flow_cells.float()) * flow_valid.unsqueeze(2)
    return torch.cat([vehicle[:, 1:].float(), flow.flatten(1, 2)], dim=1)


class FlowGuidedPredictor(nn.Module):
    """The paper's network; see the module docstring.

    Args:
        config: sizes and output mode.
    """

    def __init__(self, config: FlowGuidedConfig):
        super().__init__()
        self.config = config
        c_in = len(config.input_channels)
        g = config.groupnorm_groups
        hidden = config.convlstm_hidden
        widths = config.encoder_channels
        self.encoder = FrameEncoder(c_in, widths, g)
        self.temporal = ConvLSTM(widths[-1], hidden, config.convlstm_layers, config.kernel_size)
        self.present_distribution = DistributionModule(
            hidden,
            config.distribution_channels,
            config.latent_dim,
            min_log_sigma=config.min_log_sigma,
            max_log_sigma=config.max_log_sigma,
            groups=g,
        )
        # Future GT at feature resolution: Y_{t+1..t+P} and the normalised flow (2 each).
        self.future_distribution = DistributionModule(
            hidden + 3 * config.horizon,
            config.distribution_channels,
            config.latent_dim,
            min_log_sigma=config.min_log_sigma,
            max_log_sigma=config.max_log_sigma,
            groups=g,
        )
        self.decoder = nn.ModuleList(
            ConvGRUCell(hidden + config.latent_dim, hidden, config.kernel_size)
            for _ in range(config.gru_units_per_step)
        )
        skip_channels = (c_in, *widths[:-1])
        self.present_head = UpsamplingHead(hidden, skip_channels, 1, g)
        # The future head has one branch per output: sharing its convolutions between the
        # grids and the flows let the warp's gradient drown the grids' (the semantic
        # channel stalled below 0.5 on a store), as it did before flows were output in cells.
        self.future_head: UpsamplingHead | None = None
        self.flow_head: UpsamplingHead | None = None
        if config.predicts_semantics:
            self.future_head = UpsamplingHead(hidden, skip_channels, 1, g)
        if config.predicts_flow:
            self.flow_head = UpsamplingHead(hidden, skip_channels, 2, g)

    def encode(self, inputs: torch.Tensor) -> Encoding:
        """Encoder, ConvLSTM, present Gaussian and present head (no latent needed).

        Args:
            inputs: (B, T, C, H, W) float32 frames t-2..t; C is all six stored channels or
                the configured ``input_channels``.
        """
        cfg = self.config
        x = select_channels(inputs, cfg.input_channels)
        b, t, c, full_h, full_w = x.shape
        d = cfg.downsample
        if full_h % d or full_w % d:
            raise ValueError(
                f"input grid {full_h} x {full_w} must be divisible by input_downsample * "
                f"2**len(encoder_channels) = {d}"
            )
        r = cfg.input_downsample
        if r > 1:
            x = F.avg_pool2d(x.reshape(b * t, c, full_h, full_w), r)
            x = x.reshape(b, t, c, full_h // r, full_w // r)
        h, w = x.shape[-2:]
        feats = self.encoder(x.reshape(b * t, c, h, w))
        deepest = feats[-1]
        state = self.temporal(deepest.reshape(b, t, *deepest.shape[1:]))  # (B, hidden, h/D, w/D)
        skips = [x[:, -1]] + [f.reshape(b, t, *f.shape[1:])[:, -1] for f in feats[:-1]]
        present_mu, present_log_sigma = self.present_distribution(state)
        present_logits = _upsample(self.present_head(state, skips), (full_h, full_w))
        return Encoding(
            state=state,
            skips=skips,
            present_mu=present_mu,
            present_log_sigma=present_log_sigma,
            present_logits=present_logits,
        )

    def decode(self, enc: Encoding, z: torch.Tensor) -> ModelOutput:
        """ConvGRU decoder and future head for one latent sample z (B, L)."""
        cfg = self.config
        state = enc.state
        b = state.shape[0]
        h, w = enc.skips[0].shape[-2:]  # the network's grid (input / input_downsample)
        full = (int(enc.present_logits.shape[-2]), int(enc.present_logits.shape[-1]))
        z_map = z[:, :, None, None].expand(-1, -1, *state.shape[-2:])
        hiddens = [state] * len(self.decoder)
        step_in = state
        outs = []
        for _ in range(cfg.horizon):
            x_u = step_in
            for u, cell in enumerate(self.decoder):
                hiddens[u] = cell(torch.cat([x_u, z_map], dim=1), hiddens[u])
                x_u = hiddens[u]
            outs.append(x_u)
            step_in = x_u
        future_feats = torch.stack(outs, dim=1)  # (B, P, hidden, h/D, w/D)
        p = cfg.horizon
        rep_skips = [s.unsqueeze(1).expand(-1, p, *s.shape[1:]).flatten(0, 1) for s in enc.skips]
        feats_flat = future_feats.flatten(0, 1)  # (B P, hidden, h/D, w/D)

        present_probs = torch.sigmoid(enc.present_logits.float())
        future_logits = flow = warped = None
        if self.future_head is not None:
            sem = self.future_head(feats_flat, rep_skips)  # (B P, 1, h, w)
            future_logits = _upsample(sem, full).reshape(b, p, 1, *full)
        if self.flow_head is not None:
            flow_cells = self.flow_head(feats_flat, rep_skips).float()  # (B P, 2, h, w)
            # The head outputs cells of its grid; normalising here keeps the gradient that
            # the warp sends back (about W / 2 per unit of normalised flow) on the scale of
            # the semantic logits', so the flow does not drown the shared head. Normalised
            # flow does not depend on the resolution, so it is upsampled as it is.
            flow = _upsample(flow_cells_to_normalised(flow_cells), full)
            flow = flow.reshape(b, p, 2, *full)
            warped = recursive_warp(present_probs, flow)
        return ModelOutput(
            present_logits=enc.present_logits,
            present_probs=present_probs,
            future_logits=future_logits,
            flow=flow,
            warped=warped,
            present_mu=enc.present_mu,
            present_log_sigma=enc.present_log_sigma,
        )

    def forward(
        self,
        inputs: torch.Tensor,
        future_gt: torch.Tensor | None = None,
        latent: LatentMode = "present_mean",
    ) -> ModelOutput:
        """Predict the present and future grids.

        Args:
            inputs: (B, T, C, H, W) float32, the input frames t-2..t; C is all six stored
                channels or the configured ``input_channels``.
            future_gt: (B, 3P, H, W) float32 from :func:`future_gt_tensor`, required when
                ``latent == "future"`` and used (for the KL) whenever given.
            latent: how the latent sample is drawn (see ``LatentMode``).

        Returns:
            :class:`ModelOutput`; ``future_logits`` is None in flow-only mode and ``flow`` /
            ``warped`` are None in semantics-only mode.
        """
        if latent not in LATENT_MODES:
            raise ValueError(f"latent must be one of {LATENT_MODES}, got {latent!r}")
        enc = self.encode(inputs)
        future_mu = future_log_sigma = None
        if future_gt is not None:
            size = (int(enc.state.shape[-2]), int(enc.state.shape[-1]))
            gt_small = F.adaptive_avg_pool2d(future_gt.to(enc.state.dtype), size)
            future_mu, future_log_sigma = self.future_distribution(
                torch.cat([enc.state, gt_small], dim=1)
            )
        if latent == "future":
            if future_mu is None or future_log_sigma is None:
                raise ValueError("latent='future' needs future_gt (training mode)")
            z = future_mu + torch.exp(future_log_sigma) * torch.randn_like(future_mu)
        elif latent == "present_sample":
            z = self.sample_present(enc)
        else:
            z = enc.present_mu
        out = self.decode(enc, z)
        out.future_mu, out.future_log_sigma = future_mu, future_log_sigma
        return out

    @staticmethod
    def sample_present(enc: Encoding) -> torch.Tensor:
        """One sample (B, L) of the present Gaussian (global torch RNG)."""
        return enc.present_mu + torch.exp(enc.present_log_sigma) * torch.randn_like(enc.present_mu)

    def sample(self, inputs: torch.Tensor, num_samples: int) -> list[ModelOutput]:
        """``num_samples`` futures from the present distribution; the encoder runs once."""
        enc = self.encode(inputs)
        return [self.decode(enc, self.sample_present(enc)) for _ in range(num_samples)]
