"""The preprocessing config: everything that decides the content of a store."""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Mapping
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
_SECTION_CLASSES: dict[str, type] = {
    "filter": FilterConfig,
    "ground_truth": GroundTruthConfig,
    "allocentric": AllocentricConfig,
}


def _type_name(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(hint))
    if origin is tuple:
        plural = {int: "integers", float: "numbers", bool: "booleans", str: "strings"}
        inner = typing.get_args(hint)[0]
        return f"a list of {plural.get(inner, _type_name(inner))}"
    names = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
    return names.get(hint, "null" if hint is type(None) else getattr(hint, "__name__", str(hint)))


def _fits(value: Any, hint: Any) -> bool:
    """Whether a JSON value has the type ``hint`` (values are checked by the config itself)."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        return isinstance(value, str) or value in typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_fits(value, a) for a in typing.get_args(hint))
    if origin is tuple:
        inner = typing.get_args(hint)[0]
        return isinstance(value, (list, tuple)) and all(_fits(v, inner) for v in value)
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    return True  # a type JSON cannot hold: left to the config class


def check_section_types(cls: type, data: Mapping[str, Any], section: str) -> None:
    """Check the JSON types of a config section against the fields of its dataclass, so that a
    wrong type is named before anything runs (a float particle count would otherwise pass the
    range checks and fail deep in the filter).

    Raises:
        ConfigError: naming the first field of the wrong type, e.g. ``filter.num_persistent``.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"config section {section!r} must be a JSON object, got {data!r}")
    hints = typing.get_type_hints(cls)
    for key, value in data.items():
        hint = hints.get(key)
        if hint is None:
            continue  # unknown keys are named by the section's own from_dict
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            check_section_types(hint, value, f"{section}.{key}")
        elif not _fits(value, hint):
            raise ConfigError(
                f"config field {section}.{key} must be {_type_name(hint)}, got {value!r} "
                f"({type(value).__name__}); fix it in the --config file"
            )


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
        for name, cls in _SECTION_CLASSES.items():
            if name in data:
                check_section_types(cls, data[name], name)
        for name in ("semantics", "lidar_rate"):
            if name in data and not isinstance(data[name], str):
                raise ConfigError(f"config field {name} must be a string, got {data[name]!r}")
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
