"""PredRNN baseline (Wang et al. 2017/2022; thuml/predrnn-pytorch's ST-LSTM), BCE-trained.

Fed the paper's 4-channel semantic-OGM frames (unknown, dynamic, static, semantics),
patch-wise (space-to-depth by ``patch_size``). It predicts the vehicle grid of t+1..t+P
autoregressively; each prediction re-enters as the semantics channel of the next input
frame, with the occupancy-state channels held at those of t (the window has no future DOGM).
No scheduled sampling and no decoupling loss (thuml's PredRNN-V2 extras) are used.
The present grid Y_t is not predicted: its "prediction" is the input semantics at t.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from predictor.config import PredRNNConfig
from predictor.model.outputs import LatentMode, ModelOutput, select_channels


class SpatioTemporalLSTMCell(nn.Module):
    """thuml's ST-LSTM cell (no layer norm): memory C (temporal) and M (zig-zag spatial).

    Args:
        in_channels: channels of x_t.
        num_hidden: channels of h, c and m.
        kernel_size: odd kernel.
        forget_bias: added to both forget gates.
    """

    def __init__(self, in_channels: int, num_hidden: int, kernel_size: int, forget_bias: float):
        super().__init__()
        pad = kernel_size // 2
        self.num_hidden = num_hidden
        self.forget_bias = forget_bias
        self.conv_x = nn.Conv2d(in_channels, 7 * num_hidden, kernel_size, padding=pad)
        self.conv_h = nn.Conv2d(num_hidden, 4 * num_hidden, kernel_size, padding=pad)
        self.conv_m = nn.Conv2d(num_hidden, 3 * num_hidden, kernel_size, padding=pad)
        self.conv_o = nn.Conv2d(2 * num_hidden, num_hidden, kernel_size, padding=pad)
        self.conv_last = nn.Conv2d(2 * num_hidden, num_hidden, kernel_size=1)

    def forward(
        self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor, m: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step; all (B, *, h, w). Returns (h_new, c_new, m_new)."""
        i_x, f_x, g_x, i_xp, f_xp, g_xp, o_x = torch.chunk(self.conv_x(x), 7, dim=1)
        i_h, f_h, g_h, o_h = torch.chunk(self.conv_h(h), 4, dim=1)
        i_m, f_m, g_m = torch.chunk(self.conv_m(m), 3, dim=1)
        i_t = torch.sigmoid(i_x + i_h)
        f_t = torch.sigmoid(f_x + f_h + self.forget_bias)
        g_t = torch.tanh(g_x + g_h)
        c_new = f_t * c + i_t * g_t
        i_tp = torch.sigmoid(i_xp + i_m)
        f_tp = torch.sigmoid(f_xp + f_m + self.forget_bias)
        g_tp = torch.tanh(g_xp + g_m)
        m_new = f_tp * m + i_tp * g_tp
        mem = torch.cat([c_new, m_new], dim=1)
        o_t = torch.sigmoid(o_x + o_h + self.conv_o(mem))
        h_new = o_t * torch.tanh(self.conv_last(mem))
        return h_new, c_new, m_new


class PredRNN(nn.Module):
    """The PredRNN baseline; see the module docstring.

    Args:
        config: sizes and input channels.
    """

    def __init__(self, config: PredRNNConfig):
        super().__init__()
        self.config = config
        p = config.patch_size
        c_in = len(config.input_channels) * p * p
        self.cells = nn.ModuleList(
            SpatioTemporalLSTMCell(
                c_in if i == 0 else config.num_hidden,
                config.num_hidden,
                config.kernel_size,
                config.forget_bias,
            )
            for i in range(config.num_layers)
        )
        self.conv_last = nn.Conv2d(config.num_hidden, p * p, kernel_size=1)

    def forward(
        self,
        inputs: torch.Tensor,
        future_gt: torch.Tensor | None = None,
        latent: LatentMode = "present_mean",
    ) -> ModelOutput:
        """Predict Y_{t+1..t+P}.

        Args:
            inputs: (B, T, C, H, W) float32 frames t-2..t, all six stored channels or the
                configured four; H and W divisible by ``patch_size``.
            future_gt, latent: ignored (the signature of every predictor).

        Returns:
            :class:`ModelOutput` with ``future_logits`` (B, P, 1, H, W) and
            ``present_probs`` = the input semantics at t (``present_predicted`` False).
        """
        del future_gt, latent
        cfg = self.config
        x = select_channels(inputs, cfg.input_channels)
        b, t_in, c, h, w = x.shape
        p = cfg.patch_size
        if h % p or w % p:
            raise ValueError(f"input grid {h} x {w} must be divisible by patch_size {p}")
        hp, wp = h // p, w // p
        zeros = x.new_zeros(b, cfg.num_hidden, hp, wp)
        hs = [zeros] * len(self.cells)
        cs = [zeros] * len(self.cells)
        m = zeros
        state_channels = x[:, -1, :-1]  # (B, C-1, H, W), held for the future frames
        logits: list[torch.Tensor] = []
        frame = x[:, 0]
        for step in range(t_in + cfg.horizon - 1):
            if step < t_in:
                frame = x[:, step]
            else:
                frame = torch.cat([state_channels, torch.sigmoid(logits[-1])], dim=1)
            inp = F.pixel_unshuffle(frame, p)
            for i, cell in enumerate(self.cells):
                hs[i], cs[i], m = cell(inp if i == 0 else hs[i - 1], hs[i], cs[i], m)
            if step >= t_in - 1:
                logits.append(F.pixel_shuffle(self.conv_last(hs[-1]), p))  # (B, 1, H, W)
        future_logits = torch.stack(logits, dim=1)
        return ModelOutput(
            present_logits=None,
            present_probs=x[:, -1, -1:].float(),
            future_logits=future_logits,
            flow=None,
            warped=None,
            present_predicted=False,
        )
