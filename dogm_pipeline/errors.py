"""Errors of the pipeline. Every message names the file, token or parameter and says what to do."""


class DogmError(Exception):
    """Base class of every error the pipeline raises on bad input or bad state."""


class DataRootError(DogmError):
    """The dataroot, version folder or one of its tables is missing or unreadable."""


class SensorDataError(DogmError):
    """A sensor file (point cloud, image) is missing, truncated or holds invalid values."""


class ConfigError(DogmError, ValueError):
    """A configuration value is out of range; the message names the parameter."""


class StoreError(DogmError):
    """A store is missing, of another schema version or config, or fails validation."""
