"""Building blocks: convolution blocks, ConvLSTM and ConvGRU cells.

All tensors are (B, C, H, W) float; recurrent states have the spatial size of their input.
"""

from __future__ import annotations

import torch
from torch import nn


def group_norm(channels: int, groups: int) -> nn.GroupNorm:
    """GroupNorm with the largest group count <= ``groups`` that divides ``channels``.

    GroupNorm keeps no running statistics, so training and evaluation compute the same
    function and a resumed run needs no extra state.
    """
    g = max(1, min(groups, channels))
    while channels % g:
        g -= 1
    return nn.GroupNorm(g, channels)


#: Slope of the leaky ReLU. With a plain ReLU the few vehicle cells of a grid can fall into
#: a region where every channel before the output layer is off; no gradient then reaches
#: them and the future head's grid stalls at sigmoid(bias) < 0.5 (seen on a store).
LEAKY_SLOPE = 0.1


class ConvBlock(nn.Sequential):
    """Conv (kernel 3) -> GroupNorm -> leaky ReLU, optionally with stride 2."""

    def __init__(self, in_channels: int, out_channels: int, *, stride: int = 1, groups: int = 8):
        super().__init__(
            nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=1, bias=False),
            group_norm(out_channels, groups),
            nn.LeakyReLU(LEAKY_SLOPE, inplace=True),
        )


class ConvLSTMCell(nn.Module):
    """Convolutional LSTM cell (Shi et al. 2015), gates from one convolution.

    Args:
        in_channels: channels of the input x.
        hidden: channels of h and c.
        kernel_size: odd kernel of the gate convolution.
    """

    def __init__(self, in_channels: int, hidden: int, kernel_size: int = 3):
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(
            in_channels + hidden, 4 * hidden, kernel_size, padding=kernel_size // 2
        )

    def forward(
        self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One step; ``state`` (h, c) each (B, hidden, H, W), zeros when None."""
        if state is None:
            zeros = x.new_zeros(x.shape[0], self.hidden, x.shape[2], x.shape[3])
            state = (zeros, zeros)
        h, c = state
        i, f, g, o = torch.chunk(self.gates(torch.cat([x, h], dim=1)), 4, dim=1)
        c_new = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h_new = torch.sigmoid(o) * torch.tanh(c_new)
        return h_new, c_new


class ConvLSTM(nn.Module):
    """A stack of ConvLSTM layers run over a sequence.

    Args:
        in_channels: channels of each input frame.
        hidden: channels of every layer.
        num_layers: stacked layers (paper: 4).
        kernel_size: odd kernel of the gates.
    """

    def __init__(self, in_channels: int, hidden: int, num_layers: int, kernel_size: int = 3):
        super().__init__()
        self.cells = nn.ModuleList(
            ConvLSTMCell(in_channels if i == 0 else hidden, hidden, kernel_size)
            for i in range(num_layers)
        )

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, T, C, H, W) -> the top layer's hidden state after the last frame, (B, hidden, H, W)."""
        states: list[tuple[torch.Tensor, torch.Tensor] | None] = [None] * len(self.cells)
        top = frames[:, 0]
        for t in range(frames.shape[1]):
            x = frames[:, t]
            for i, cell in enumerate(self.cells):
                h, c = cell(x, states[i])
                states[i] = (h, c)
                x = h
            top = x
        return top


class ConvGRUCell(nn.Module):
    """Convolutional GRU cell (FIERY's SpatialGRU without its normalisation).

    Args:
        in_channels: channels of the input x.
        hidden: channels of the state h.
        kernel_size: odd kernel.
    """

    def __init__(self, in_channels: int, hidden: int, kernel_size: int = 3):
        super().__init__()
        pad = kernel_size // 2
        self.update_reset = nn.Conv2d(in_channels + hidden, 2 * hidden, kernel_size, padding=pad)
        self.candidate = nn.Conv2d(in_channels + hidden, hidden, kernel_size, padding=pad)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """One step: (B, in, H, W), (B, hidden, H, W) -> new state (B, hidden, H, W)."""
        z, r = torch.chunk(torch.sigmoid(self.update_reset(torch.cat([x, h], dim=1))), 2, dim=1)
        h_tilde = torch.tanh(self.candidate(torch.cat([x, r * h], dim=1)))
        return (1.0 - z) * h + z * h_tilde
