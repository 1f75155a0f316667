"""The floor any model must beat: every future grid is the present semantics channel."""

from __future__ import annotations

import torch
from torch import nn

from data_schemas import v1
from predictor.data.batch import INPUT_CHANNELS
from predictor.model.outputs import LatentMode, ModelOutput

#: Name under which ``dogm evaluate`` accepts this baseline in place of a run directory.
COPY_PRESENT = "copy-present"


class CopyPresent(nn.Module):
    """Y_hat_{t+k} = semantics channel of the input at t, for k = 0..P; no flow.

    Args:
        horizon: future steps P.
        input_channels: the channel names of the tensors it is given (must contain
            ``semantics``); all six stored channels by default.
    """

    def __init__(
        self, horizon: int = v1.FUTURE_FRAMES, input_channels: tuple[str, ...] = INPUT_CHANNELS
    ):
        super().__init__()
        if "semantics" not in input_channels:
            raise ValueError(f"input_channels must contain 'semantics', got {input_channels}")
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.horizon = horizon
        self.input_channels = input_channels
        self.semantics_index = input_channels.index("semantics")

    def forward(
        self,
        inputs: torch.Tensor,
        future_gt: torch.Tensor | None = None,
        latent: LatentMode = "present_mean",
    ) -> ModelOutput:
        """(B, T, C, H, W) -> present (B, 1, H, W) and future (B, P, 1, H, W) probabilities."""
        del future_gt, latent
        if inputs.ndim != 5 or inputs.shape[2] != len(self.input_channels):
            raise ValueError(
                f"inputs must be (B, T, {len(self.input_channels)}, H, W) with channels "
                f"{self.input_channels}, got {tuple(inputs.shape)}"
            )
        present = inputs[:, -1, self.semantics_index : self.semantics_index + 1].float()
        future = present.unsqueeze(1).expand(-1, self.horizon, -1, -1, -1)
        return ModelOutput(
            present_logits=None,
            present_probs=present.clamp(0.0, 1.0),
            future_logits=None,
            future_probs=future.clamp(0.0, 1.0),
            flow=None,
            warped=None,
        )
