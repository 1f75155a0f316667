"""The root of every dogm-flow error, and the two errors every package shares.

Every package (``dogm_pipeline``, ``predictor``, ``data_schemas``) raises subclasses of
:class:`DogmFlowError` on bad input or bad state, so the CLI turns all of them into one line in
one place. :class:`ConfigError` is the one class of configuration errors everywhere; it is a
``ValueError`` too, so callers that catch ``ValueError`` keep working.
"""


class DogmFlowError(Exception):
    """Base class of every error dogm-flow raises on bad input or bad state."""


class ConfigError(DogmFlowError, ValueError):
    """A configuration value is out of range or of the wrong type; the message names it."""


class StoreError(DogmFlowError):
    """A store is missing, of another schema version, malformed, or fails validation."""
