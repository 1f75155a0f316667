"""Windows of a scene and their allo-centric inputs (CONVENTIONS.md §1-§3)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.allocentric.resample import DYNAMIC, STATIC, UNKNOWN, resample_dogm
from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose, GridSpec

#: Keyframes per window t-2..t+4, inputs t-2..t, targets t..t+4.
WINDOW_FRAMES = 7
INPUT_FRAMES = 3
PRESENT_INDEX = 2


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


def window_count(num_keyframes: int) -> int:
    """Windows of a scene: one per run of 7 consecutive keyframes (40 keyframes -> 34)."""
    return max(0, num_keyframes - WINDOW_FRAMES + 1)


def window_keyframes(window_in_scene: int) -> range:
    """Keyframe indices t-2..t+4 of the scene's window number ``window_in_scene``."""
    return range(window_in_scene, window_in_scene + WINDOW_FRAMES)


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
            raise ValueError(f"samples_per_side must be in [1, 8], got {self.samples_per_side}")


def input_frame(
    frame: DogmGrid,
    world_from_target: FlatPose,
    semantics: NDArray[np.float32],
    config: AllocentricConfig,
    target: GridSpec = OUTPUT_GRID,
) -> NDArray[np.float32]:
    """(6, H, W) float32 input channels of one DOGM frame in the target frame.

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
    return np.stack(
        [states[UNKNOWN], states[DYNAMIC], states[STATIC], velocity[0], velocity[1], semantics]
    ).astype(np.float32)


def window_inputs(
    frames: Sequence[DogmGrid],
    world_from_present: FlatPose,
    semantics: Sequence[NDArray[np.float32]],
    config: AllocentricConfig,
    target: GridSpec = OUTPUT_GRID,
) -> NDArray[np.float32]:
    """(3, 6, H, W) float32 inputs of a window: DOGMs t-2..t moved into the ego frame at t."""
    if len(frames) != INPUT_FRAMES or len(semantics) != INPUT_FRAMES:
        raise ValueError(f"expected {INPUT_FRAMES} frames and semantics grids")
    return np.stack(
        [
            input_frame(f, world_from_present, s, config, target)
            for f, s in zip(frames, semantics, strict=True)
        ]
    )
