"""Allo-centric transform: DOGM grids moved into the flat ego frame of a window's present."""

from dogm_pipeline.allocentric.resample import (
    resample_dogm,
    source_pixel_from_target_pixel,
    vector_rotation,
)
from dogm_pipeline.allocentric.window import (
    INPUT_FRAMES,
    PRESENT_INDEX,
    WINDOW_FRAMES,
    AllocentricConfig,
    DogmGrid,
    input_frame,
    window_count,
    window_inputs,
    window_keyframes,
)

__all__ = [
    "INPUT_FRAMES",
    "PRESENT_INDEX",
    "WINDOW_FRAMES",
    "AllocentricConfig",
    "DogmGrid",
    "input_frame",
    "resample_dogm",
    "source_pixel_from_target_pixel",
    "vector_rotation",
    "window_count",
    "window_inputs",
    "window_keyframes",
]
