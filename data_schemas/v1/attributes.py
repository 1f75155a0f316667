"""Typed root attributes of a schema-v1 store: what every reader may rely on.

The root group's attributes are JSON; :func:`parse_root_attributes` turns them into
:class:`RootAttributes` and reports every problem, so that a reader never digs in the raw
dictionary or falls back to a default on a malformed store.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from data_schemas.errors import StoreError
from data_schemas.v1.layout import window_count

#: Attributes of the root group; each key must be present (``last_run`` may be absent).
ROOT_ATTRIBUTES: dict[str, str] = {
    "schema_version": "SCHEMA_VERSION of the package that wrote the store",
    "config": "the full preprocessing config (dict), compared on resume",
    "source": "{'dataroot': str, 'version': str}",
    "code_version": "dogm-flow version and git commit that wrote the store",
    "counts": "{'scenes': int, 'windows': int, 'windows_per_split': {split: int}}",
    "scenes": "ordered list of {'name', 'split', 'keyframes', 'window_start', 'window_stop'}",
}
#: Written after each run; optional.
OPTIONAL_ROOT_ATTRIBUTES: dict[str, str] = {
    "last_run": "summary of the last preprocessing run (written, skipped, failed scenes)",
}
#: The semantics source whose inputs hold the annotations: results made with it are the
#: oracle upper bound, and every report must say so.
ORACLE_SEMANTICS = "gt"
#: The semantics source of zeros (DOGM only).
NO_SEMANTICS = "none"


def semantics_label(name: str) -> str:
    """How summaries and reports name a store's semantics source."""
    if name == ORACLE_SEMANTICS:
        return f"{name} (oracle upper bound: the inputs hold the annotations)"
    if name == NO_SEMANTICS:
        return f"{name} (zeros: DOGM only)"
    return f"{name} (camera model)" if name == "lss" else name


#: The keys of the config's ``ground_truth`` section that readers use.
GROUND_TRUTH_KEYS: tuple[str, ...] = (
    "include_two_wheelers",
    "flow_mode",
    "dynamic_speed_mps",
    "positive_coverage",
)


@dataclass(frozen=True, kw_only=True)
class SceneEntry:
    """One scene of the store: where its windows go, fixed from the tables before any filtering.

    Attributes:
        name: scene name (unique in the store).
        split: train / val / mini_train / ... (CONVENTIONS.md §1).
        keyframes: keyframes of the scene.
        window_start, window_stop: its windows are ``[window_start, window_stop)``.
    """

    name: str
    split: str
    keyframes: int
    window_start: int
    window_stop: int

    def __post_init__(self) -> None:
        if self.window_stop - self.window_start != window_count(self.keyframes):
            raise StoreError(
                f"scene {self.name}: windows [{self.window_start}, {self.window_stop}) do not "
                f"match its {self.keyframes} keyframes ({window_count(self.keyframes)} windows)"
            )

    @property
    def num_windows(self) -> int:
        return self.window_stop - self.window_start

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "split": self.split,
            "keyframes": self.keyframes,
            "window_start": self.window_start,
            "window_stop": self.window_stop,
        }

    @staticmethod
    def from_json(data: Mapping[str, Any]) -> SceneEntry:
        """Raises StoreError: a key is missing or of the wrong type."""
        try:
            entry = SceneEntry(
                name=_typed(data, "name", str),
                split=_typed(data, "split", str),
                keyframes=_typed(data, "keyframes", int),
                window_start=_typed(data, "window_start", int),
                window_stop=_typed(data, "window_stop", int),
            )
        except (KeyError, TypeError, AttributeError) as exc:
            raise StoreError(f"scene entry {dict(data)!r}: {exc}") from None
        return entry


@dataclass(frozen=True, kw_only=True)
class Source:
    """Where the store was made from."""

    dataroot: str
    version: str


@dataclass(frozen=True, kw_only=True)
class Counts:
    """Scenes and windows of the store, and windows per split."""

    scenes: int
    windows: int
    windows_per_split: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class GroundTruthSettings:
    """The ground-truth settings of the store that a reader needs (state them in results).

    Attributes:
        include_two_wheelers: bicycles and motorcycles counted as vehicles.
        flow_mode: ``centroid`` (the paper's) or ``rigid``.
        dynamic_speed_mps: speed from which an instance is dynamic.
        positive_coverage: coverage from which a cell is a vehicle positive.
    """

    include_two_wheelers: bool
    flow_mode: str
    dynamic_speed_mps: float
    positive_coverage: float


@dataclass(frozen=True, kw_only=True)
class RootAttributes:
    """The root attributes of a store (see ROOT_ATTRIBUTES)."""

    schema_version: str
    config: dict[str, Any]
    source: Source
    code_version: str
    counts: Counts
    scenes: tuple[SceneEntry, ...]
    last_run: dict[str, Any] | None = None

    @property
    def ground_truth(self) -> GroundTruthSettings:
        """The ground-truth settings of the config (validated by the parser)."""
        gt = self.config["ground_truth"]
        return GroundTruthSettings(
            include_two_wheelers=bool(gt["include_two_wheelers"]),
            flow_mode=str(gt["flow_mode"]),
            dynamic_speed_mps=float(gt["dynamic_speed_mps"]),
            positive_coverage=float(gt["positive_coverage"]),
        )

    @property
    def semantics(self) -> str:
        """Name of the semantics source of the inputs' last channel (``gt`` is the oracle)."""
        return str(self.config.get("semantics", ""))

    @property
    def semantics_model(self) -> dict[str, Any] | None:
        """The trained model of a learned semantics source (run_dir, checkpoint_sha256,
        preset, steps, val_iou, val_split), or None."""
        record = self.config.get("semantics_model")
        return dict(record) if isinstance(record, dict) else None

    def scene(self, name: str) -> SceneEntry:
        """The entry of scene ``name``.

        Raises:
            StoreError: no such scene in the store.
        """
        for entry in self.scenes:
            if entry.name == name:
                return entry
        raise StoreError(f"scene {name!r} is not in the store; it has {len(self.scenes)} scenes")

    def to_json(self) -> dict[str, Any]:
        out = {
            "schema_version": self.schema_version,
            "config": self.config,
            "source": {"dataroot": self.source.dataroot, "version": self.source.version},
            "code_version": self.code_version,
            "counts": {
                "scenes": self.counts.scenes,
                "windows": self.counts.windows,
                "windows_per_split": dict(self.counts.windows_per_split),
            },
            "scenes": [s.to_json() for s in self.scenes],
        }
        if self.last_run is not None:
            out["last_run"] = self.last_run
        return out


def _typed(data: Mapping[str, Any], key: str, kind: type) -> Any:
    if key not in data:
        raise KeyError(f"missing key {key!r}")
    value = data[key]
    if kind is int and isinstance(value, bool) or not isinstance(value, kind):
        raise TypeError(f"{key!r} must be {kind.__name__}, got {value!r}")
    return value


def root_attribute_problems(attrs: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Every problem of the root attributes as (location, message) pairs; empty when valid."""
    problems: list[tuple[str, str]] = []
    where = "/attributes"
    for key in ROOT_ATTRIBUTES:
        if key not in attrs:
            problems.append((where, f"missing attribute {key!r}"))
    config = attrs.get("config")
    if "config" in attrs and not isinstance(config, dict):
        problems.append((f"{where}/config", f"must be an object, got {type(config).__name__}"))
    elif isinstance(config, dict):
        gt = config.get("ground_truth")
        if not isinstance(gt, dict):
            problems.append((f"{where}/config", "missing section 'ground_truth'"))
        else:
            for key in GROUND_TRUTH_KEYS:
                if key not in gt:
                    problems.append((f"{where}/config/ground_truth", f"missing key {key!r}"))
    source = attrs.get("source")
    if "source" in attrs and not (
        isinstance(source, dict)
        and isinstance(source.get("dataroot"), str)
        and isinstance(source.get("version"), str)
    ):
        problems.append((f"{where}/source", f"must be {ROOT_ATTRIBUTES['source']}, got {source!r}"))
    counts = attrs.get("counts")
    if "counts" in attrs:
        if not isinstance(counts, dict):
            problems.append((f"{where}/counts", f"must be an object, got {counts!r}"))
        else:
            for key in ("scenes", "windows"):
                value = counts.get(key)
                if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                    problems.append(
                        (f"{where}/counts", f"{key!r} must be an int >= 0, got {value!r}")
                    )
            if not isinstance(counts.get("windows_per_split", {}), dict):
                problems.append((f"{where}/counts", "'windows_per_split' must be an object"))
    scenes = attrs.get("scenes")
    if "scenes" in attrs:
        if not isinstance(scenes, list):
            problems.append((f"{where}/scenes", f"must be a list, got {type(scenes).__name__}"))
        else:
            problems += _scene_list_problems(scenes, counts if isinstance(counts, dict) else {})
    return problems


def _scene_list_problems(scenes: list[Any], counts: Mapping[str, Any]) -> list[tuple[str, str]]:
    problems: list[tuple[str, str]] = []
    expected_start = 0
    names: dict[str, int] = {}
    for i, raw in enumerate(scenes):
        where = f"/attributes/scenes[{i}]"
        if not isinstance(raw, dict):
            problems.append((where, f"must be an object, got {raw!r}"))
            continue
        try:
            entry = SceneEntry.from_json(raw)
        except StoreError as exc:
            problems.append((where, str(exc)))
            continue
        if entry.name in names:
            problems.append(
                (where, f"scene name {entry.name!r} repeats scenes[{names[entry.name]}]")
            )
        names.setdefault(entry.name, i)
        if entry.window_start != expected_start:
            problems.append(
                (where, f"window_start {entry.window_start}, expected {expected_start}")
            )
        expected_start = entry.window_stop
    windows = counts.get("windows")
    if isinstance(windows, int) and not problems and expected_start != windows:
        problems.append(
            (
                "/attributes/scenes",
                f"scenes end at window {expected_start}, counts.windows is {windows}",
            )
        )
    scene_count = counts.get("scenes")
    if isinstance(scene_count, int) and scene_count != len(scenes):
        problems.append(
            ("/attributes/counts", f"counts.scenes = {scene_count} but {len(scenes)} scenes listed")
        )
    return problems


def parse_root_attributes(attrs: Mapping[str, Any], *, where: str = "store") -> RootAttributes:
    """Typed root attributes.

    Raises:
        StoreError: naming ``where`` and every problem (see :func:`root_attribute_problems`).
    """
    problems = root_attribute_problems(attrs)
    if problems:
        listed = "; ".join(f"{loc}: {msg}" for loc, msg in problems[:5])
        more = f" (and {len(problems) - 5} more)" if len(problems) > 5 else ""
        raise StoreError(
            f"{where} has malformed root attributes: {listed}{more}; run dogm validate"
        )
    counts = attrs["counts"]
    return RootAttributes(
        schema_version=str(attrs["schema_version"]),
        config=dict(attrs["config"]),
        source=Source(dataroot=attrs["source"]["dataroot"], version=attrs["source"]["version"]),
        code_version=str(attrs["code_version"]),
        counts=Counts(
            scenes=counts["scenes"],
            windows=counts["windows"],
            windows_per_split=dict(counts.get("windows_per_split", {})),
        ),
        scenes=tuple(SceneEntry.from_json(s) for s in attrs["scenes"]),
        last_run=attrs.get("last_run"),
    )
