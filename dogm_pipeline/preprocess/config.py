"""The preprocessing config: everything that decides the content of a store."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from dogm_pipeline.allocentric import AllocentricConfig
from dogm_pipeline.errors import ConfigError
from dogm_pipeline.filter import FilterConfig
from dogm_pipeline.ground_truth import GroundTruthConfig
from dogm_pipeline.semantics import (
    SemanticsModelRecord,
    semantics_source_names,
    source_needs_model,
)

LidarRate = Literal["auto", "sweeps", "keyframes"]
LIDAR_RATES: tuple[str, ...] = ("auto", "sweeps", "keyframes")
_SECTIONS = ("filter", "ground_truth", "allocentric", "semantics", "semantics_model", "lidar_rate")
#: The semantics of a config that names none: the cameras' (``lss``), as a pipeline that
#: claims camera semantics should; ``gt`` (the oracle) and ``none`` are asked for by name.
DEFAULT_SEMANTICS = "lss"


@dataclass(frozen=True, kw_only=True)
class PreprocessConfig:
    """Everything that decides the content of a store (written into its attributes).

    Attributes:
        filter: the DOGM filter.
        ground_truth: vehicle classes, flow mode, coverage sampling, dynamic threshold.
        allocentric: resampling of the DOGMs into the window frame.
        semantics: name of the semantics source (``lss``, ``gt``, ``none``, or any registered
            one); ``lss`` by default.
        semantics_model: the trained model of a source that needs one (``lss``): its run,
            checkpoint hash, preset and validation IoU.
        lidar_rate: ``auto`` (sweeps where present), ``sweeps`` or ``keyframes``.
    """

    filter: FilterConfig = field(default_factory=FilterConfig)
    ground_truth: GroundTruthConfig = field(default_factory=GroundTruthConfig)
    allocentric: AllocentricConfig = field(default_factory=AllocentricConfig)
    semantics: str = DEFAULT_SEMANTICS
    semantics_model: SemanticsModelRecord | None = None
    lidar_rate: LidarRate = "auto"

    def __post_init__(self) -> None:
        if self.semantics not in semantics_source_names():
            raise ConfigError(
                f"semantics must be one of {list(semantics_source_names())}, got {self.semantics!r}"
            )
        if self.semantics_model is not None and not source_needs_model(self.semantics):
            raise ConfigError(
                f"--semantics-model is for a learned source (lss); semantics {self.semantics!r} "
                "runs no model: drop --semantics-model or pass --semantics lss"
            )
        if self.lidar_rate not in LIDAR_RATES:
            raise ConfigError(
                f"lidar_rate must be auto, sweeps or keyframes, got {self.lidar_rate!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        return {
            "filter": self.filter.to_dict(),
            "ground_truth": self.ground_truth.to_dict(),
            "allocentric": {"samples_per_side": self.allocentric.samples_per_side},
            "semantics": self.semantics,
            "semantics_model": None
            if self.semantics_model is None
            else self.semantics_model.to_dict(),
            "lidar_rate": self.lidar_rate,
        }

    def check_runnable(self) -> None:
        """Raise ConfigError when the semantics source needs a model and none is recorded."""
        if source_needs_model(self.semantics) and self.semantics_model is None:
            raise ConfigError(
                f"semantics {self.semantics!r} (the default) needs a trained camera model: pass "
                "--semantics-model RUN (made by dogm lss train), or --semantics gt (the oracle "
                "upper bound) or --semantics none"
            )

    @staticmethod
    def from_dict(data: dict[str, Any]) -> PreprocessConfig:
        """Inverse of :meth:`to_dict`; missing sections take their defaults."""
        unknown = sorted(set(data) - set(_SECTIONS))
        if unknown:
            raise ConfigError(f"unknown preprocess config keys {unknown}")
        try:
            return PreprocessConfig(
                filter=FilterConfig.from_dict(data["filter"])
                if "filter" in data
                else FilterConfig(),
                ground_truth=GroundTruthConfig.from_dict(data.get("ground_truth", {})),
                allocentric=AllocentricConfig(**data.get("allocentric", {})),
                semantics=data.get("semantics", DEFAULT_SEMANTICS),
                semantics_model=None
                if data.get("semantics_model") is None
                else SemanticsModelRecord.from_dict(data["semantics_model"]),
                lidar_rate=data.get("lidar_rate", "auto"),
            )
        except ConfigError:
            raise
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"bad preprocess config: {exc}") from None

    @staticmethod
    def from_file(path: Path) -> PreprocessConfig:
        """A config from a JSON file of :meth:`to_dict` form (sections may be partial)."""
        try:
            data = json.loads(Path(path).read_text())
        except FileNotFoundError:
            raise ConfigError(f"config file {path} does not exist") from None
        except json.JSONDecodeError as exc:
            raise ConfigError(f"config file {path} is not valid JSON: {exc}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"config file {path} must hold a JSON object")
        return PreprocessConfig.from_dict(data)

    @staticmethod
    def load(
        path: Path | None = None,
        *,
        semantics: str | None = None,
        semantics_model: SemanticsModelRecord | None = None,
        flow_mode: str | None = None,
        lidar_rate: str | None = None,
    ) -> PreprocessConfig:
        """The config of ``path`` (defaults when None) with the given fields replaced."""
        data = (PreprocessConfig.from_file(path) if path else PreprocessConfig()).to_dict()
        if semantics is not None:
            data["semantics"] = semantics
            if semantics_model is None and not source_needs_model(semantics):
                data["semantics_model"] = None
        if semantics_model is not None:
            data["semantics_model"] = semantics_model.to_dict()
        if flow_mode is not None:
            data["ground_truth"]["flow_mode"] = flow_mode
        if lidar_rate is not None:
            data["lidar_rate"] = lidar_rate
        return PreprocessConfig.from_dict(data)
