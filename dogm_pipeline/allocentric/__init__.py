"""Allo-centric transform: DOGM grids moved into the flat ego frame of a window's present."""

from dogm_pipeline.allocentric.resample import (
    resample_dogm,
    resample_probability,
    source_pixel_from_target_pixel,
    vector_rotation,
)
from dogm_pipeline.allocentric.window import (
    AllocentricConfig,
    DogmGrid,
    input_frame,
    window_inputs,
)

__all__ = [
    "AllocentricConfig",
    "DogmGrid",
    "input_frame",
    "resample_dogm",
    "resample_probability",
    "source_pixel_from_target_pixel",
    "vector_rotation",
    "window_inputs",
]
