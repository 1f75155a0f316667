"""Errors of the predictor package; messages name the file or parameter and what to do.

:class:`ConfigError` and :class:`StoreError` are the classes every package shares (defined in
:mod:`data_schemas.errors`); :class:`CheckpointError` and :class:`TrainingDivergedError` are
the training engine's (:mod:`predictor.engine.errors`), raised by the loop the predictor trains with.
"""

from data_schemas.errors import ConfigError, DogmFlowError, StoreError
from predictor.engine.errors import CheckpointError, TrainingDivergedError

__all__ = [
    "CheckpointError",
    "ConfigError",
    "PredictorError",
    "StoreError",
    "TrainingDivergedError",
]


class PredictorError(DogmFlowError):
    """Base class of the predictor's own errors on bad input or bad state."""
