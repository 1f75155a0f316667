"""Seeded synthetic training windows: moving rectangles with consistent ground truth.

Each window holds a few axis-aligned "vehicles" moving at constant velocity (some parked)
and a few static obstacles, rendered for the 7 keyframes t-2..t+4 with exact sub-cell
box coverage, one instance id per vehicle, the paper's backward centroid flow and
DOGM-like inputs (unknown / dynamic / static / velocity / semantics, CONVENTIONS.md §3).
It stands in for a store in unit tests, the overfitting test and ``dogm bench train``.

A sample is a dict with the fields of :class:`predictor.data.batch.WindowBatch` without
the batch axis; :func:`collate_windows` stacks samples into a ``WindowBatch``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from data_schemas import v1
from predictor.data.batch import WindowBatch
from predictor.errors import ConfigError

#: Keyframe spacing, in seconds, and cell size of the output grid (CONVENTIONS.md §1-2).
STEP_S = v1.KEYFRAME_PERIOD_US * 1e-6
CELL_M = v1.GRID_RESOLUTION_M


@dataclass(frozen=True, kw_only=True)
class SyntheticWindowConfig:
    """Shape and content of the synthetic windows.

    Attributes:
        grid_cells: H = W of the grid.
        num_vehicles: (min, max) vehicles per window.
        vehicle_length_cells, vehicle_width_cells: (min, max) box sizes in cells.
        max_speed_cells_per_step: largest |velocity| in cells per keyframe step.
        parked_fraction: probability that a vehicle does not move.
        num_obstacles: static non-vehicle rectangles per window.
        unknown_level: unknown probability of free-looking cells.
        noise: amplitude of the uniform noise on the input probabilities.
    """

    grid_cells: int = 64
    num_vehicles: tuple[int, int] = (1, 3)
    vehicle_length_cells: tuple[float, float] = (7.0, 11.0)
    vehicle_width_cells: tuple[float, float] = (4.0, 6.0)
    max_speed_cells_per_step: float = 3.0
    parked_fraction: float = 0.3
    num_obstacles: int = 2
    unknown_level: float = 0.2
    noise: float = 0.02

    def __post_init__(self) -> None:
        if self.grid_cells < 16:
            raise ConfigError(f"grid_cells must be >= 16, got {self.grid_cells}")
        lo, hi = self.num_vehicles
        if not 1 <= lo <= hi:
            raise ConfigError(f"num_vehicles must be (min, max) with 1 <= min <= max, got {lo, hi}")
        for name in ("vehicle_length_cells", "vehicle_width_cells"):
            a, b = getattr(self, name)
            if not 0 < a <= b:
                raise ConfigError(f"{name} must be (min, max) with 0 < min <= max, got {a, b}")
        if self.max_speed_cells_per_step < 0:
            raise ConfigError("max_speed_cells_per_step must be >= 0")
        if not 0.0 <= self.parked_fraction <= 1.0:
            raise ConfigError(f"parked_fraction must be in [0, 1], got {self.parked_fraction}")
        if self.num_obstacles < 0:
            raise ConfigError(f"num_obstacles must be >= 0, got {self.num_obstacles}")
        if not 0.0 <= self.unknown_level < 1.0 or not 0.0 <= self.noise < 0.5:
            raise ConfigError("unknown_level must be in [0, 1) and noise in [0, 0.5)")


def box_coverage(grid_cells: int, row0: float, row1: float, col0: float, col1: float) -> np.ndarray:
    """Exact area coverage of the axis-aligned box [row0, row1] x [col0, col1] per cell.

    Coordinates are continuous cell units (cell (r, c) spans [r, r+1] x [c, c+1]).

    Returns:
        (H, W) float32 in [0, 1].
    """
    edges = np.arange(grid_cells, dtype=np.float64)
    rows = np.clip(np.minimum(edges + 1, row1) - np.maximum(edges, row0), 0.0, 1.0)
    cols = np.clip(np.minimum(edges + 1, col1) - np.maximum(edges, col0), 0.0, 1.0)
    return (rows[:, None] * cols[None, :]).astype(np.float32)


def make_window(rng: np.random.Generator, config: SyntheticWindowConfig, index: int = 0) -> dict:
    """One synthetic window as a sample dict (see the module docstring).

    Returns:
        inputs (3, 6, H, W) float32; vehicle (5, H, W) float32 coverage; flow (4, 2, H, W)
        float32 cells (col, row); flow_valid (4, H, W) bool; instance (5, H, W) int64;
        instance_dynamic (K,) bool; index () int64.
    """
    n = config.grid_cells
    num = int(rng.integers(config.num_vehicles[0], config.num_vehicles[1] + 1))
    coverage = np.zeros((num, v1.WINDOW_FRAMES, n, n), np.float32)
    velocity = np.zeros((num, 2), np.float64)  # (col, row) cells/step
    for i in range(num):
        length = rng.uniform(*config.vehicle_length_cells)
        width = rng.uniform(*config.vehicle_width_cells)
        along_rows = bool(rng.integers(0, 2))
        size_r, size_c = (length, width) if along_rows else (width, length)
        speed = 0.0
        if rng.uniform() >= config.parked_fraction:
            speed = rng.uniform(1.0, max(1.0, config.max_speed_cells_per_step))
            speed *= 1.0 if rng.integers(0, 2) else -1.0
        v = np.array([0.0, speed]) if along_rows else np.array([speed, 0.0])
        velocity[i] = v
        # Centre at t, kept inside the grid at t.
        cr = rng.uniform(size_r / 2 + 1, n - size_r / 2 - 1)
        cc = rng.uniform(size_c / 2 + 1, n - size_c / 2 - 1)
        for f in range(v1.WINDOW_FRAMES):
            dt = v1.FRAME_OFFSETS[f]
            r = cr + v[1] * dt
            c = cc + v[0] * dt
            coverage[i, f] = box_coverage(
                n, r - size_r / 2, r + size_r / 2, c - size_c / 2, c + size_c / 2
            )
    vehicle = coverage.max(axis=0)  # (frames, H, W)
    instance = np.zeros((v1.WINDOW_FRAMES, n, n), np.int64)
    for i in range(num):
        instance[coverage[i] >= v1.POSITIVE_COVERAGE] = i + 1
    present_in_frame = (coverage >= v1.POSITIVE_COVERAGE).any(axis=(2, 3))  # (num, frames)

    flow = np.zeros((v1.FUTURE_FRAMES, 2, n, n), np.float32)
    flow_valid = np.zeros((v1.FUTURE_FRAMES, n, n), bool)
    for k in range(v1.FUTURE_FRAMES):
        f = v1.PRESENT_INDEX + 1 + k  # frame index of t+1+k
        for i in range(num):
            cells = instance[f] == i + 1
            if not present_in_frame[i, f - 1]:
                continue
            flow[k, 0][cells] = -velocity[i, 0]  # centroid(t+k-1) - centroid(t+k)
            flow[k, 1][cells] = -velocity[i, 1]
            flow_valid[k][cells] = True

    obstacles = np.zeros((n, n), np.float32)
    for _ in range(config.num_obstacles):
        r0, c0 = rng.uniform(0, n - 4, size=2)
        h, w = rng.uniform(2, 6, size=2)
        obstacles = np.maximum(obstacles, box_coverage(n, r0, r0 + h, c0, c0 + w))

    moving = (np.abs(velocity).sum(axis=1) > 0).astype(np.float32)
    ch = {name: i for i, name in enumerate(v1.INPUT_CHANNELS)}
    inputs = np.zeros((v1.INPUT_FRAMES, len(v1.INPUT_CHANNELS), n, n), np.float32)
    for f in range(v1.INPUT_FRAMES):
        dyn = (coverage[:, f] * moving[:, None, None]).max(axis=0)
        parked = (coverage[:, f] * (1.0 - moving)[:, None, None]).max(axis=0)
        static = np.maximum(parked, obstacles)
        occ = np.clip(dyn + static, 0.0, 1.0)
        unknown = config.unknown_level * (1.0 - occ)
        noise = rng.uniform(-config.noise, config.noise, size=(3, n, n)).astype(np.float32)
        inputs[f, ch["unknown"]] = np.clip(unknown + noise[0], 0.0, 1.0)
        inputs[f, ch["dynamic"]] = np.clip(dyn * 0.9 + noise[1], 0.0, 1.0)
        inputs[f, ch["static"]] = np.clip(static * 0.9 + noise[2], 0.0, 1.0)
        for i in range(num):
            on = coverage[i, f] >= v1.POSITIVE_COVERAGE
            # m/s = cells/step * m/cell / s/step
            inputs[f, ch["velocity_u"]][on] = velocity[i, 0] * CELL_M / STEP_S
            inputs[f, ch["velocity_v"]][on] = velocity[i, 1] * CELL_M / STEP_S
        inputs[f, ch["semantics"]] = vehicle[f]
    speed_mps = np.linalg.norm(velocity, axis=1) * CELL_M / STEP_S
    instance_dynamic = np.concatenate([[False], speed_mps >= v1.DYNAMIC_SPEED_MPS])
    return {
        "inputs": torch.from_numpy(inputs),
        "vehicle": torch.from_numpy(vehicle[v1.PRESENT_INDEX :].copy()),
        "flow": torch.from_numpy(flow),
        "flow_valid": torch.from_numpy(flow_valid),
        "instance": torch.from_numpy(instance[v1.PRESENT_INDEX :].copy()),
        "instance_dynamic": torch.from_numpy(instance_dynamic.astype(bool)),
        "index": torch.tensor(index, dtype=torch.int64),
    }


class SyntheticWindows(Dataset):
    """A map-style Dataset of ``length`` seeded synthetic windows (window i is fixed by
    ``seed`` and i, whatever the order or the process that reads it).

    Args:
        length: number of windows.
        seed: base seed.
        config: window shape and content.
    """

    def __init__(
        self, length: int, seed: int = 0, config: SyntheticWindowConfig | None = None
    ) -> None:
        if length < 1:
            raise ConfigError(f"length must be >= 1, got {length}")
        self.length = length
        self.seed = seed
        self.config = config or SyntheticWindowConfig()

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, i: int) -> dict:
        if not 0 <= i < self.length:
            raise IndexError(f"window {i} out of range [0, {self.length})")
        rng = np.random.default_rng([self.seed, i])
        return make_window(rng, self.config, index=i)


def collate_windows(samples: Sequence[dict]) -> WindowBatch:
    """Stack sample dicts into a :class:`WindowBatch`; ``instance_dynamic`` is padded with
    False to the largest instance count of the batch."""
    if not samples:
        raise ValueError("cannot collate an empty list of samples")
    k = max(int(s["instance_dynamic"].shape[0]) for s in samples)
    dyn = torch.zeros((len(samples), k), dtype=torch.bool)
    for j, s in enumerate(samples):
        dyn[j, : s["instance_dynamic"].shape[0]] = s["instance_dynamic"]
    return WindowBatch(
        inputs=torch.stack([s["inputs"] for s in samples]),
        vehicle=torch.stack([s["vehicle"] for s in samples]),
        flow=torch.stack([s["flow"] for s in samples]),
        flow_valid=torch.stack([s["flow_valid"] for s in samples]),
        instance=torch.stack([s["instance"] for s in samples]),
        instance_dynamic=dyn,
        index=torch.stack([torch.as_tensor(s["index"], dtype=torch.int64) for s in samples]),
    )
