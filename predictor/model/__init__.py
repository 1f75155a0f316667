"""The flow-guided predictor network, its building blocks and the model factory."""

from __future__ import annotations

from torch import nn

from predictor.config import FlowGuidedConfig, ModelConfig, PredRNNConfig
from predictor.model.distribution import DistributionModule, kl_diagonal_gaussians
from predictor.model.network import FlowGuidedPredictor, future_gt_tensor
from predictor.model.outputs import (
    LATENT_MODES,
    LatentMode,
    ModelOutput,
    Prediction,
    select_channels,
)


def build_model(config: ModelConfig) -> nn.Module:
    """The network of a model config (flow-guided predictor or PredRNN baseline)."""
    if isinstance(config, FlowGuidedConfig):
        return FlowGuidedPredictor(config)
    if isinstance(config, PredRNNConfig):
        from predictor.baselines.predrnn import PredRNN

        return PredRNN(config)
    raise TypeError(f"unknown model config type {type(config).__name__}")


__all__ = [
    "LATENT_MODES",
    "DistributionModule",
    "FlowGuidedPredictor",
    "LatentMode",
    "ModelOutput",
    "Prediction",
    "build_model",
    "future_gt_tensor",
    "kl_diagonal_gaussians",
    "select_channels",
]
