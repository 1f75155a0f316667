"""Errors of the pipeline. Every message names the file, token or parameter and says what to do.

:class:`ConfigError` and :class:`StoreError` are the classes every package shares (defined in
:mod:`data_schemas.errors`); the others are the pipeline's own.
"""

from data_schemas.errors import ConfigError, DogmFlowError, StoreError

__all__ = [
    "ConfigError",
    "DataRootError",
    "DogmError",
    "DogmFlowError",
    "PreprocessError",
    "SensorDataError",
    "StoreError",
]


class DogmError(DogmFlowError):
    """Base class of the pipeline's own errors on bad input or bad state."""


class DataRootError(DogmError):
    """The dataroot, version folder or one of its tables is missing or unreadable."""


class SensorDataError(DogmError):
    """A sensor file (point cloud, image) is missing, truncated or holds invalid values."""


class PreprocessError(DogmError):
    """A scene failed (without --keep-going) or the request is inconsistent."""
