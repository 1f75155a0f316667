"""Errors of the pictures: a request that cannot be drawn or written as asked."""

from dogm_pipeline.errors import DogmError


class RenderError(DogmError):
    """A figure or animation cannot be written (e.g. the writer of a format is missing)."""
