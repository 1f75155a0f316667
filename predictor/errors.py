"""Errors of the predictor package; messages name the file or parameter and what to do.

:class:`ConfigError` and :class:`StoreError` are the classes every package shares (defined in
:mod:`data_schemas.errors`).
"""

from data_schemas.errors import ConfigError, DogmFlowError, StoreError

__all__ = [
    "CheckpointError",
    "ConfigError",
    "PredictorError",
    "StoreError",
    "TrainingDivergedError",
]


class PredictorError(DogmFlowError):
    """Base class of the predictor's own errors on bad input or bad state."""


class CheckpointError(PredictorError):
    """A checkpoint or run directory is missing, incompatible or corrupt."""


class TrainingDivergedError(PredictorError):
    """The loss became NaN or infinite."""
