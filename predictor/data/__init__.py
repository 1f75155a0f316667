"""Reading dogm-flow stores for training."""

from predictor.data.batch import INPUT_CHANNELS, WindowBatch

__all__ = ["INPUT_CHANNELS", "WindowBatch"]
