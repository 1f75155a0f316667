"""What a benchmark run is: :class:`BenchmarkConfig` and the layout of its output folder."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from predictor.ablation import ablation_presets
from predictor.config import preset
from predictor.errors import ConfigError

#: Semantics sources of the stores, in report order: no camera, the camera stage, the oracle.
SEMANTICS_SOURCES = ("none", "lss", "gt")
#: Camera preset of each predictor size.
CAMERA_PRESETS = {"tiny": "tiny", "paper": "lss"}

#: Options that decide the data and what the points measure (the training batch, the
#: evaluated windows): a folder made with other values cannot be resumed.
DATA_FIELDS = (
    "scenes",
    "val_scenes",
    "seconds",
    "world_seed",
    "camera_preset",
    "camera_steps",
    "preprocess",
    "batch_size",
    "max_windows",
)


@dataclass(frozen=True, kw_only=True)
class BenchmarkConfig:
    """A benchmark: world, camera model, stores, training runs and their evaluation.

    Attributes:
        scenes: synthetic scenes in all (train + val).
        val_scenes: the last ``val_scenes`` of them are the held-out validation split.
        seconds: length of each scene (20 s as nuScenes).
        world_seed: seed of the world and of the camera model's training.
        size: ``tiny`` (the ``tiny-`` presets, CPU) or ``paper``.
        rows: presets trained on every store (default: Table I's six rows and PredRNN).
        semantics: stores to build, by semantics source (``none``, ``lss``, ``gt``).
        seeds: training seeds per row and store: ``first_seed`` .. ``first_seed + seeds - 1``.
        first_seed: the first of them (machines may share a folder's seeds out between
            them: ``--first-seed 0 --seeds 1`` on one, ``--first-seed 1 --seeds 1`` on
            another, then ``--seeds 2 --report-only``).
        steps: the learning-curve points, increasing: every run is evaluated on the val
            split after each number of optimiser steps; the last is the training budget.
        camera_preset: the camera model (``tiny`` or ``lss``).
        camera_steps: training steps of the camera model (on the train split).
        batch_size: overrides the presets' batch size (None: keep it).
        max_windows: evaluate only the first N val windows (None: all).
        device: ``auto``, ``cpu`` or ``cuda[:i]`` for training and evaluation.
        preprocess: the preprocess config (``PreprocessConfig.to_dict`` form, sections may
            be partial) of every store, its semantics fields replaced per store; None: the
            defaults (the filter at the LiDAR's sweep rate).
    """

    scenes: int = 40
    val_scenes: int = 10
    seconds: float = 20.0
    world_seed: int = 0
    size: Literal["tiny", "paper"] = "tiny"
    rows: tuple[str, ...] | None = None
    semantics: tuple[str, ...] = SEMANTICS_SOURCES
    seeds: int = 2
    first_seed: int = 0
    steps: tuple[int, ...] = (250, 500, 1000)
    camera_preset: str = "tiny"
    camera_steps: int = 3000
    batch_size: int | None = None
    max_windows: int | None = None
    device: str = "auto"
    preprocess: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.scenes < 2:
            raise ConfigError(f"--scenes must be >= 2 (train and val), got {self.scenes}")
        if not 1 <= self.val_scenes < self.scenes:
            raise ConfigError(
                f"--val-scenes must be in [1, --scenes - 1] = [1, {self.scenes - 1}], "
                f"got {self.val_scenes}"
            )
        if not self.seconds > 0:
            raise ConfigError(f"--seconds must be > 0, got {self.seconds}")
        if self.size not in CAMERA_PRESETS:
            raise ConfigError(f"--preset must be 'tiny' or 'paper', got {self.size!r}")
        for name in self.row_presets:
            preset(name)  # raises UnknownPresetError naming the known presets
        bad = [s for s in self.semantics if s not in SEMANTICS_SOURCES]
        if bad or not self.semantics or len(set(self.semantics)) != len(self.semantics):
            raise ConfigError(
                f"--semantics must name distinct sources among {list(SEMANTICS_SOURCES)}, "
                f"got {list(self.semantics)}"
            )
        if self.seeds < 1:
            raise ConfigError(f"--seeds must be >= 1, got {self.seeds}")
        if self.first_seed < 0:
            raise ConfigError(f"--first-seed must be >= 0, got {self.first_seed}")
        if not self.steps or min(self.steps) < 1 or list(self.steps) != sorted(set(self.steps)):
            raise ConfigError(
                f"--steps must be increasing positive step counts, e.g. 250,500,1000; got "
                f"{','.join(map(str, self.steps))}"
            )
        if self.camera_steps < 1:
            raise ConfigError(f"--camera-steps must be >= 1, got {self.camera_steps}")
        if self.batch_size is not None and self.batch_size < 1:
            raise ConfigError(f"--batch-size must be >= 1, got {self.batch_size}")
        if self.max_windows is not None and self.max_windows < 1:
            raise ConfigError(f"--max-windows must be >= 1, got {self.max_windows}")

    @property
    def row_presets(self) -> tuple[str, ...]:
        """The presets trained on each store, in report order."""
        return self.rows if self.rows is not None else tuple(ablation_presets(self.size))

    @property
    def seed_list(self) -> range:
        """The training seeds of the runs."""
        return range(self.first_seed, self.first_seed + self.seeds)

    @property
    def train_scenes(self) -> int:
        return self.scenes - self.val_scenes

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["rows"] = list(self.row_presets)
        data["semantics"] = list(self.semantics)
        data["steps"] = list(self.steps)
        return data

    @staticmethod
    def from_dict(data: dict[str, Any]) -> BenchmarkConfig:
        known = {f.name for f in dataclasses.fields(BenchmarkConfig)}
        values: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k in known
        }
        return BenchmarkConfig(**values)

    def data_mismatch(self, other: BenchmarkConfig) -> list[str]:
        """``--option old -> new`` for each data-deciding option that differs from ``other``."""

        def value(config: BenchmarkConfig, name: str) -> str:
            return json.dumps(getattr(config, name), sort_keys=True)

        return [
            f"--{name.replace('_', '-')} {value(other, name)} -> {value(self, name)}"
            if name != "preprocess"
            else "--config (another preprocess config)"
            for name in DATA_FIELDS
            if value(self, name) != value(other, name)
        ]


@dataclass(frozen=True)
class BenchmarkLayout:
    """Where each stage writes under the benchmark folder ``root``."""

    root: Path

    @property
    def manifest(self) -> Path:
        return self.root / "benchmark.json"

    @property
    def world(self) -> Path:
        return self.root / "world"

    @property
    def camera(self) -> Path:
        return self.root / "camera"

    def store(self, semantics: str) -> Path:
        return self.root / "stores" / f"{semantics}.zarr"

    def runs(self, semantics: str, seed: int) -> Path:
        return self.root / "runs" / semantics / f"seed-{seed}"

    def curve_point(self, semantics: str, seed: int, steps: int) -> Path:
        return self.runs(semantics, seed) / "curve" / f"steps-{steps}.json"

    def copy_present(self, semantics: str) -> Path:
        return self.root / "runs" / semantics / "copy-present.json"

    @property
    def results(self) -> Path:
        return self.root / "benchmark-results.json"

    @property
    def markdown(self) -> Path:
        return self.root / "benchmark.md"


def read_manifest(layout: BenchmarkLayout) -> dict[str, Any] | None:
    """The manifest of an earlier run in the folder, or None."""
    if not layout.manifest.exists():
        return None
    try:
        data: dict[str, Any] = json.loads(layout.manifest.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(
            f"{layout.manifest} is not a benchmark manifest ({exc}); choose another OUT or "
            "delete the file to start over"
        ) from exc
    return data
