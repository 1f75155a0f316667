"""Pluggable sources of the semantics input channel (CONVENTIONS.md §3, channel 5).

A source is any object with a ``name`` and a pure ``__call__(scene, keyframe_index, grid,
world_from_grid) -> (H, W) float32`` grid in [0, 1] of the keyframe's vehicle semantics on
``grid`` placed at ``world_from_grid``. Sources are registered by name with a factory taking
a :class:`SemanticsContext`; the pipeline only ever calls :func:`make_semantics_source`, so a
new source (the camera/LSS one) plugs in by registering itself, without pipeline changes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.geometry import FlatPose, GridSpec
from dogm_pipeline.ground_truth import GroundTruthConfig, vehicle_coverage
from dogm_pipeline.sensors.records import SceneRecord


@runtime_checkable
class SemanticsSource(Protocol):
    """Vehicle semantics of one keyframe on a target grid."""

    @property
    def name(self) -> str:
        """Registered name of the source (recorded in the store's config)."""
        ...

    def __call__(
        self, scene: SceneRecord, keyframe_index: int, grid: GridSpec, world_from_grid: FlatPose
    ) -> NDArray[np.float32]:
        """(H, W) float32 in [0, 1] for keyframe ``keyframe_index`` of ``scene``."""
        ...


@dataclass(frozen=True, kw_only=True)
class SemanticsContext:
    """What a source may need to set itself up (a camera source reads images from dataroot)."""

    dataroot: Path | None = None
    version: str | None = None
    ground_truth: GroundTruthConfig = field(default_factory=GroundTruthConfig)


@dataclass(frozen=True)
class GroundTruthSemantics:
    """The oracle: the vehicle coverage of the keyframe's own annotations (an upper bound)."""

    ground_truth: GroundTruthConfig
    name: str = "gt"

    def __call__(
        self, scene: SceneRecord, keyframe_index: int, grid: GridSpec, world_from_grid: FlatPose
    ) -> NDArray[np.float32]:
        return vehicle_coverage(
            scene.keyframes[keyframe_index], grid, world_from_grid, self.ground_truth
        )


@dataclass(frozen=True)
class NoSemantics:
    """Zeros: the DOGM-only ablation."""

    name: str = "none"

    def __call__(
        self, scene: SceneRecord, keyframe_index: int, grid: GridSpec, world_from_grid: FlatPose
    ) -> NDArray[np.float32]:
        return np.zeros(grid.shape, np.float32)


SemanticsFactory = Callable[[SemanticsContext], SemanticsSource]
_REGISTRY: dict[str, SemanticsFactory] = {}


def register_semantics_source(name: str, factory: SemanticsFactory) -> None:
    """Register (or replace) the factory of source ``name``."""
    _REGISTRY[name] = factory


def semantics_source_names() -> tuple[str, ...]:
    """Registered source names, sorted."""
    return tuple(sorted(_REGISTRY))


def make_semantics_source(name: str, context: SemanticsContext) -> SemanticsSource:
    """The source registered as ``name``.

    Raises:
        ConfigError: unknown name (the message lists the registered ones).
    """
    if name not in _REGISTRY:
        raise ConfigError(
            f"semantics source {name!r} is unknown; choose one of {list(semantics_source_names())}"
        )
    return _REGISTRY[name](context)


register_semantics_source("gt", lambda ctx: GroundTruthSemantics(ctx.ground_truth))
register_semantics_source("none", lambda ctx: NoSemantics())

__all__ = [
    "GroundTruthSemantics",
    "NoSemantics",
    "SemanticsContext",
    "SemanticsFactory",
    "SemanticsSource",
    "make_semantics_source",
    "register_semantics_source",
    "semantics_source_names",
]
