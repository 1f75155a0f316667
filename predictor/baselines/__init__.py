"""Baselines evaluated through the same commands: PredRNN and copy-the-present."""

from predictor.baselines.copy_present import COPY_PRESENT, CopyPresent
from predictor.baselines.predrnn import PredRNN, SpatioTemporalLSTMCell

__all__ = ["COPY_PRESENT", "CopyPresent", "PredRNN", "SpatioTemporalLSTMCell"]
