"""What models return: raw training outputs and the probability-only prediction."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch

from predictor.data.batch import INPUT_CHANNELS

#: How the latent sample of the CVAE is drawn.
#: ``future``: from the future distribution (training; needs the future ground truth);
#: ``present_sample``: a random sample of the present distribution (multimodal inference);
#: ``present_mean``: its mean (deterministic evaluation).
LatentMode = Literal["future", "present_sample", "present_mean"]
LATENT_MODES: tuple[str, ...] = ("future", "present_sample", "present_mean")


@dataclass
class Prediction:
    """Probabilities for evaluation, on the input grid (H, W).

    Attributes:
        present: (B, 1, H, W) float32 in [0, 1], Y_hat_t.
        present_predicted: False when ``present`` is the input semantics passed through
            (PredRNN predicts no present grid); evaluation then does not report it.
        semantic: (B, P, 1, H, W) float32 in [0, 1], Y_hat_{t+1..t+P}, or None.
        warped: (B, P, 1, H, W) float32 in [0, 1], W_hat_{t+1..t+P}, or None.
        flow: (B, P, 2, H, W) float32 normalised backward flow (d_col / W, d_row / H),
            grid axes (col, row), or None.
    """

    present: torch.Tensor
    semantic: torch.Tensor | None
    warped: torch.Tensor | None
    flow: torch.Tensor | None
    present_predicted: bool = True


@dataclass
class ModelOutput:
    """Raw outputs of a model forward pass (float32 unless under autocast).

    Attributes:
        present_logits: (B, 1, H, W) logits of Y_hat_t, or None (PredRNN).
        present_probs: (B, 1, H, W) probabilities of Y_hat_t (always set).
        future_logits: (B, P, 1, H, W) logits of Y_hat_{t+1..t+P}, or None.
        flow: (B, P, 2, H, W) normalised backward flow, or None.
        warped: (B, P, 1, H, W) probabilities W_hat_{t+1..t+P}, or None.
        present_mu, present_log_sigma: (B, L) present Gaussian, or None.
        future_mu, future_log_sigma: (B, L) future Gaussian (training only), or None.
        future_probs: (B, P, 1, H, W) probabilities of models without logits (baselines);
            when None, :meth:`prediction` uses sigmoid(future_logits).
        present_predicted: False when ``present_probs`` is the input semantics passed
            through rather than a prediction (PredRNN).
    """

    present_logits: torch.Tensor | None
    present_probs: torch.Tensor
    future_logits: torch.Tensor | None
    flow: torch.Tensor | None
    warped: torch.Tensor | None
    present_mu: torch.Tensor | None = None
    present_log_sigma: torch.Tensor | None = None
    future_mu: torch.Tensor | None = None
    future_log_sigma: torch.Tensor | None = None
    future_probs: torch.Tensor | None = None
    present_predicted: bool = True

    def prediction(self) -> Prediction:
        """Detached float32 probabilities."""

        def f(t: torch.Tensor | None) -> torch.Tensor | None:
            return None if t is None else t.detach().float()

        semantic = self.future_probs
        if semantic is None and self.future_logits is not None:
            semantic = torch.sigmoid(self.future_logits.float())
        return Prediction(
            present=self.present_probs.detach().float(),
            semantic=f(semantic),
            warped=f(self.warped),
            flow=f(self.flow),
            present_predicted=self.present_predicted,
        )


class ChannelSelectionError(ValueError):
    """Input tensor channels do not match the configured ``input_channels``."""


def select_channels(inputs: torch.Tensor, names: tuple[str, ...]) -> torch.Tensor:
    """The configured channels of an input batch.

    Args:
        inputs: (B, T, C, H, W); C is either ``len(INPUT_CHANNELS)`` (all channels in the
            stored order, selected here) or ``len(names)`` (already selected by the loader).
        names: the channel names the model wants, in order.

    Returns:
        (B, T, len(names), H, W).
    """
    if inputs.ndim != 5:
        raise ChannelSelectionError(f"inputs must be (B, T, C, H, W), got {tuple(inputs.shape)}")
    c = inputs.shape[2]
    if tuple(names) == INPUT_CHANNELS or (c == len(names) and c != len(INPUT_CHANNELS)):
        if c != len(names):
            raise ChannelSelectionError(
                f"inputs have {c} channels but the model expects {len(names)} {names}"
            )
        return inputs
    if c == len(INPUT_CHANNELS):
        idx = [INPUT_CHANNELS.index(n) for n in names]
        return inputs[:, :, idx]
    raise ChannelSelectionError(
        f"inputs have {c} channels; expected {len(INPUT_CHANNELS)} (all of {INPUT_CHANNELS}) "
        f"or {len(names)} ({names}); select channels in the loader or change the preset"
    )
