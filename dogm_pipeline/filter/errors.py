"""Errors of the DOGM filter stage."""

from __future__ import annotations

from dogm_pipeline.errors import DogmError


class FilterError(DogmError):
    """The filter was fed inconsistent input (shapes, timestamps, poses); the message says which."""
