"""Configuration of the ground truth (CONVENTIONS.md §4)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from data_schemas import v1
from dogm_pipeline.categories import TWO_WHEELER_CATEGORIES, VEHICLE_CATEGORIES
from dogm_pipeline.errors import ConfigError

__all__ = ["TWO_WHEELER_CATEGORIES", "VEHICLE_CATEGORIES", "GroundTruthConfig"]

FlowMode = Literal["centroid", "rigid"]


@dataclass(frozen=True, kw_only=True)
class GroundTruthConfig:
    """How boxes become vehicle grids, instance maps and flows.

    Attributes:
        include_two_wheelers: count bicycles and motorcycles as vehicles (off by default; state
            it in results tables).
        flow_mode: ``centroid`` (the paper's: every cell of a vehicle gets centroid(t+k-1) -
            centroid(t+k)) or ``rigid`` (the box's SE(2) motion applied to each cell centre).
        supersample: sub-samples per cell side used to measure box coverage (coverage is
            the fraction of the supersample**2 sub-cell centres inside a box, so its step is
            1 / supersample**2).
        dynamic_speed_mps: an instance is dynamic when its mean GT speed over t..t+4 is at
            least this.
        positive_coverage: coverage from which a cell is a vehicle positive (instance maps).
        extra_categories: further category names counted as vehicles.
    """

    include_two_wheelers: bool = False
    flow_mode: FlowMode = "centroid"
    supersample: int = 4
    dynamic_speed_mps: float = v1.DYNAMIC_SPEED_MPS
    positive_coverage: float = v1.POSITIVE_COVERAGE
    extra_categories: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.flow_mode not in ("centroid", "rigid"):
            raise ConfigError(f"flow_mode must be 'centroid' or 'rigid', got {self.flow_mode!r}")
        if not 1 <= self.supersample <= 16:
            raise ConfigError(f"supersample must be in [1, 16], got {self.supersample}")
        if not self.dynamic_speed_mps >= 0:
            raise ConfigError(f"dynamic_speed_mps must be >= 0, got {self.dynamic_speed_mps}")
        if not 0 < self.positive_coverage <= 1:
            raise ConfigError(f"positive_coverage must be in (0, 1], got {self.positive_coverage}")

    @property
    def categories(self) -> tuple[str, ...]:
        """Category names counted as vehicles."""
        extra = TWO_WHEELER_CATEGORIES if self.include_two_wheelers else ()
        return VEHICLE_CATEGORIES + extra + tuple(self.extra_categories)

    def to_dict(self) -> dict[str, Any]:
        return {
            "include_two_wheelers": self.include_two_wheelers,
            "flow_mode": self.flow_mode,
            "supersample": self.supersample,
            "dynamic_speed_mps": self.dynamic_speed_mps,
            "positive_coverage": self.positive_coverage,
            "extra_categories": list(self.extra_categories),
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> GroundTruthConfig:
        known = {k: v for k, v in data.items() if k in GroundTruthConfig.__dataclass_fields__}
        if "extra_categories" in known:
            known["extra_categories"] = tuple(known["extra_categories"])
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(f"unknown ground-truth config keys {unknown}")
        return GroundTruthConfig(**known)
