"""Pluggable sources of the semantics input channel (CONVENTIONS.md §3, channel 5).

A source is any object with a ``name`` and a pure ``__call__(scene, keyframe_index, grid,
world_from_grid) -> (H, W) float32`` grid in [0, 1] of the keyframe's vehicle semantics on
``grid`` placed at ``world_from_grid``. Sources are registered by name with a factory taking
a :class:`SemanticsContext`; the pipeline only ever calls :func:`make_semantics_source`, so a
new source plugs in by registering itself, without pipeline changes.

Sources: ``lss`` (the camera network of :mod:`dogm_pipeline.semantics.camera`, the only one a
deployed system has; needs a trained model), ``gt`` (the oracle upper bound: the keyframe's
own annotations, i.e. labels leak into the inputs) and ``none`` (zeros).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from data_schemas import v1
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
class SemanticsModelRecord:
    """The trained model behind a learned source, as a store records it (in its config).

    Attributes:
        run_dir: the run directory it was read from (absolute).
        checkpoint_sha256: hex SHA-256 of its checkpoint file.
        preset: the preset it was trained from.
        steps: its optimiser steps.
        val_iou: its vehicle IoU on ``val_split`` (None: never validated).
        val_split: the split of ``val_iou``.
    """

    run_dir: str
    checkpoint_sha256: str
    preset: str
    steps: int
    val_iou: float | None
    val_split: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "run_dir": self.run_dir,
            "checkpoint_sha256": self.checkpoint_sha256,
            "preset": self.preset,
            "steps": self.steps,
            "val_iou": self.val_iou,
            "val_split": self.val_split,
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> SemanticsModelRecord:
        try:
            return SemanticsModelRecord(**data)
        except TypeError as exc:
            raise ConfigError(f"bad semantics_model record {data!r}: {exc}") from None


@dataclass(frozen=True, kw_only=True)
class SemanticsContext:
    """What a source may need to set itself up (a camera source reads images from dataroot).

    Attributes:
        dataroot, version: the dataroot being preprocessed.
        ground_truth: the ground-truth config of the store.
        model: the trained model of a learned source.
        device: where a learned source runs (``cpu``, ``cuda[:i]``).
        batch_size: keyframes per inference batch of a learned source.
    """

    dataroot: Path | None = None
    version: str | None = None
    ground_truth: GroundTruthConfig = field(default_factory=GroundTruthConfig)
    model: SemanticsModelRecord | None = None
    device: str = "cpu"
    batch_size: int = 4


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
_NEEDS_MODEL: set[str] = set()
#: The oracle's name (schema v1's): reports call it the oracle upper bound.
ORACLE = v1.ORACLE_SEMANTICS


def register_semantics_source(
    name: str, factory: SemanticsFactory, *, needs_model: bool = False
) -> None:
    """Register (or replace) the factory of source ``name``; ``needs_model``: it runs a
    trained model, which the store's config must record."""
    _REGISTRY[name] = factory
    if needs_model:
        _NEEDS_MODEL.add(name)
    else:
        _NEEDS_MODEL.discard(name)


def source_needs_model(name: str) -> bool:
    """Whether source ``name`` runs a trained model (``--semantics-model``)."""
    return name in _NEEDS_MODEL


def describe_source(name: str) -> str:
    """How reports name a source: the oracle is called the oracle upper bound."""
    return v1.semantics_label(name)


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


def _camera_source(ctx: SemanticsContext) -> SemanticsSource:
    # imported here: only the camera stage imports torch
    from dogm_pipeline.semantics.camera.source import camera_source

    return camera_source(ctx)


register_semantics_source(ORACLE, lambda ctx: GroundTruthSemantics(ctx.ground_truth))
register_semantics_source(v1.NO_SEMANTICS, lambda ctx: NoSemantics())
register_semantics_source("lss", _camera_source, needs_model=True)

__all__ = [
    "ORACLE",
    "GroundTruthSemantics",
    "NoSemantics",
    "SemanticsContext",
    "SemanticsFactory",
    "SemanticsModelRecord",
    "SemanticsSource",
    "describe_source",
    "make_semantics_source",
    "register_semantics_source",
    "semantics_source_names",
    "source_needs_model",
]
