"""Errors of the predictor package; messages name the file or parameter and what to do."""


class PredictorError(Exception):
    """Base class of every predictor error on bad input or bad state."""


class CheckpointError(PredictorError):
    """A checkpoint or run directory is missing, incompatible or corrupt."""


class TrainingDivergedError(PredictorError):
    """The loss became NaN or infinite."""
