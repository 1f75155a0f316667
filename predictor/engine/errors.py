"""Errors of the training engine; messages name the file or parameter and what to do.

:class:`ConfigError` is the class every package shares (defined in :mod:`data_schemas.errors`).
"""

from data_schemas.errors import ConfigError, DogmFlowError

__all__ = ["CheckpointError", "ConfigError", "TrainingDivergedError", "TrainingError"]


class TrainingError(DogmFlowError):
    """Base class of the engine's errors on bad input or bad state."""


class CheckpointError(TrainingError):
    """A checkpoint or run directory is missing, incompatible or corrupt."""


class TrainingDivergedError(TrainingError):
    """The loss became NaN or infinite."""
