"""Windows of a scene and their allo-centric inputs (CONVENTIONS.md §1-§3)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from data_schemas import v1
from dogm_pipeline.allocentric.resample import DYNAMIC, STATIC, UNKNOWN, resample_dogm
from dogm_pipeline.errors import ConfigError
from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose, GridSpec


class DogmGrid(Protocol):
    """What the transform needs of a DOGM frame (the filter's ``DogmFrame`` has these)."""

    @property
    def grid(self) -> GridSpec: ...

    @property
    def grid_pose(self) -> FlatPose: ...

    @property
    def states(self) -> NDArray[np.float32]: ...

    @property
    def velocity(self) -> NDArray[np.float32]: ...


@dataclass(frozen=True, kw_only=True)
class AllocentricConfig:
    """Allo-centric resampling.

    Attributes:
        samples_per_side: supersampling lattice per output cell side; 3 gives 9 source samples
            per 0.25 m cell from a 0.1 m filter grid (the source cells each cover ~1.4 samples).
    """

    samples_per_side: int = 3

    def __post_init__(self) -> None:
        if not 1 <= self.samples_per_side <= 8:
            raise ConfigError(f"samples_per_side must be in [1, 8], got {self.samples_per_side}")


def input_frame(
    frame: DogmGrid,
    world_from_target: FlatPose,
    semantics: NDArray[np.float32],
    config: AllocentricConfig,
    target: GridSpec = OUTPUT_GRID,
) -> NDArray[np.float32]:
    """(C, H, W) float32 input channels (v1.INPUT_CHANNELS) of one DOGM frame in the target frame.

    Channels (CONVENTIONS.md §3): unknown, dynamic, static (probabilities), velocity u, v (m/s,
    world-referenced, target grid channels (col, row)), semantics (the given (H, W) grid).
    """
    states, velocity = resample_dogm(
        np.asarray(frame.states, np.float32),
        np.asarray(frame.velocity, np.float32),
        frame.grid,
        frame.grid_pose,
        target,
        world_from_target,
        samples_per_side=config.samples_per_side,
    )
    channels = {
        "unknown": states[UNKNOWN],
        "dynamic": states[DYNAMIC],
        "static": states[STATIC],
        "velocity_u": velocity[0],
        "velocity_v": velocity[1],
        "semantics": semantics,
    }
    return np.stack([channels[name] for name in v1.INPUT_CHANNELS]).astype(np.float32, copy=False)


def window_inputs(
    frames: Sequence[DogmGrid],
    world_from_present: FlatPose,
    semantics: Sequence[NDArray[np.float32]],
    config: AllocentricConfig,
    target: GridSpec = OUTPUT_GRID,
) -> NDArray[np.float32]:
    """(T, C, H, W) float32 inputs of a window (v1.INPUT_FRAMES, v1.INPUT_CHANNELS): the DOGMs
    t-2..t moved into the ego frame at t."""
    if len(frames) != v1.INPUT_FRAMES or len(semantics) != v1.INPUT_FRAMES:
        raise ValueError(f"expected {v1.INPUT_FRAMES} frames and semantics grids")
    return np.stack(
        [
            input_frame(f, world_from_present, s, config, target)
            for f, s in zip(frames, semantics, strict=True)
        ]
    )
