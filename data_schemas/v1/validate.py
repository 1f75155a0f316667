"""Check a store against schema v1 and return every problem with its location.

The metadata checks read the zarr v3 ``zarr.json`` documents only (stdlib JSON), so they
need no zarr import; the value checks take numpy arrays that the caller read.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from data_schemas.v1.arrays import (
    PARTIAL_SUFFIX,
    SCENE_ARRAYS,
    SCENE_ATTRIBUTES,
    SCENE_DIMENSIONS,
    SCENES_GROUP,
    WINDOW_ARRAYS,
    WINDOW_DIMENSIONS,
    WINDOWS_GROUP,
    ArraySpec,
    DimensionSpec,
)
from data_schemas.v1.attributes import root_attribute_problems
from data_schemas.v1.codecs import CHUNK_KEY_SEPARATOR, codec_problems
from data_schemas.v1.layout import (
    INPUT_CHANNELS,
    INPUT_PROBABILITY_CHANNELS,
    MAX_INSTANCES,
    POSITIVE_COVERAGE,
)
from data_schemas.v1.store import schema_version_problem

#: Tolerance of the probability checks (float16 storage rounds to ~1e-3).
PROBABILITY_TOLERANCE = 2e-3


#: Severity of a problem that makes a store invalid.
ERROR = "error"
#: Severity of a remark that does not (e.g. an old store without chunk checksums).
NOTE = "note"


@dataclass(frozen=True, kw_only=True)
class Problem:
    """One thing wrong with a store: where (node path, index), what, and whether it makes
    the store invalid (``error``) or is a remark (``note``)."""

    location: str
    message: str
    severity: str = ERROR

    def __post_init__(self) -> None:
        if self.severity not in (ERROR, NOTE):
            raise ValueError(f"severity must be {ERROR!r} or {NOTE!r}, got {self.severity!r}")

    @property
    def is_error(self) -> bool:
        return self.severity == ERROR

    def __str__(self) -> str:
        return f"{self.location}: {self.message}"


def read_local_metadata(store_path: Path) -> dict[str, dict[str, Any]]:
    """Every ``zarr.json`` under a local store directory, keyed by node path ('' = root).

    Raises:
        FileNotFoundError: the directory has no root ``zarr.json``.
    """
    root = Path(store_path)
    if not (root / "zarr.json").is_file():
        raise FileNotFoundError(f"{root} is not a zarr v3 store (no zarr.json); check the path")
    nodes: dict[str, dict[str, Any]] = {}
    for meta in sorted(root.rglob("zarr.json")):
        rel = meta.parent.relative_to(root).as_posix()
        key = "" if rel == "." else rel
        try:
            nodes[key] = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            nodes[key] = {"_unreadable": str(exc)}
    return nodes


def _check_array(
    spec: ArraySpec,
    path: str,
    meta: Mapping[str, Any],
    dims: Mapping[str, DimensionSpec],
    sizes: dict[str, tuple[int, str]],
) -> list[Problem]:
    problems: list[Problem] = []
    if meta.get("node_type") != "array":
        return [Problem(location=path, message="expected an array, found a group")]
    if meta.get("zarr_format") != 3:
        problems.append(
            Problem(location=path, message=f"zarr_format {meta.get('zarr_format')}, expected 3")
        )
    if meta.get("data_type") != spec.dtype:
        problems.append(
            Problem(
                location=path,
                message=f"data_type {meta.get('data_type')!r}, expected {spec.dtype!r}",
            )
        )
    names = tuple(meta.get("dimension_names") or ())
    if names != spec.dims:
        problems.append(
            Problem(
                location=path, message=f"dimension_names {list(names)}, expected {list(spec.dims)}"
            )
        )
    raw_shape = meta.get("shape") or ()
    if not isinstance(raw_shape, list) or not all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in raw_shape
    ):
        problems.append(
            Problem(location=path, message=f"shape {raw_shape!r} is not a list of lengths >= 0")
        )
        return problems
    shape = tuple(raw_shape)
    if len(shape) != len(spec.dims):
        problems.append(
            Problem(
                location=path,
                message=f"shape {list(shape)} has {len(shape)} dims, expected {len(spec.dims)}",
            )
        )
        return problems
    for dim, size in zip(spec.dims, shape, strict=True):
        fixed = dims[dim].size if dim in dims else None
        if fixed is not None and size != fixed:
            problems.append(
                Problem(
                    location=path, message=f"dimension {dim!r} has length {size}, expected {fixed}"
                )
            )
        if dim in sizes and sizes[dim][0] != size:
            problems.append(
                Problem(
                    location=path,
                    message=f"dimension {dim!r} has length {size} but {sizes[dim][1]} has {sizes[dim][0]}",
                )
            )
        sizes.setdefault(dim, (size, path))
    chunk_grid = meta.get("chunk_grid", {}).get("configuration", {}).get("chunk_shape")
    expected_chunks = list(spec.chunk_shape(shape))
    if chunk_grid is not None and list(chunk_grid) != expected_chunks:
        problems.append(
            Problem(location=path, message=f"chunk_shape {chunk_grid}, expected {expected_chunks}")
        )
    fill = meta.get("fill_value")
    if spec.dtype != "string" and fill is not None and not _same_fill(fill, spec.fill_value):
        problems.append(
            Problem(location=path, message=f"fill_value {fill!r}, expected {spec.fill_value!r}")
        )
    for message in codec_problems(meta.get("codecs") or [], spec.dtype, spec.compressor):
        problems.append(Problem(location=path, message=message))
    key = meta.get("chunk_key_encoding") or {}
    separator = (key.get("configuration") or {}).get("separator", "/")
    if key.get("name") != "default" or separator != CHUNK_KEY_SEPARATOR:
        problems.append(
            Problem(
                location=path,
                message=f"chunk_key_encoding {key!r}, expected default with separator "
                f"{CHUNK_KEY_SEPARATOR!r}",
            )
        )
    units = (meta.get("attributes") or {}).get("units")
    if units != spec.units:
        problems.append(
            Problem(location=path, message=f"attribute units {units!r}, expected {spec.units!r}")
        )
    return problems


def _same_fill(found: Any, expected: float | int | bool | str) -> bool:
    if isinstance(expected, bool):
        return found is expected or found == expected
    try:
        return float(found) == float(expected)
    except (TypeError, ValueError):
        return False


def validate_metadata(nodes: Mapping[str, Mapping[str, Any]]) -> list[Problem]:
    """Every metadata problem of a store given its nodes (see :func:`read_local_metadata`)."""
    problems: list[Problem] = []
    root = nodes.get("")
    if root is None:
        return [Problem(location="zarr.json", message="missing: not a zarr v3 store")]
    if "_unreadable" in root:
        return [
            Problem(
                location="zarr.json",
                message=f"unreadable ({root['_unreadable']}): not a dogm-flow store, or a "
                "damaged one (preprocess it again)",
            )
        ]
    if root.get("node_type") != "group" or root.get("zarr_format") != 3:
        return [
            Problem(
                location="zarr.json",
                message=f"node_type {root.get('node_type')!r}, zarr_format "
                f"{root.get('zarr_format')!r}: the root of a dogm-flow store is a zarr v3 "
                "group; check the path",
            )
        ]
    attrs = root.get("attributes") or {}
    version = attrs.get("schema_version")
    version_problem = schema_version_problem(version) if version is not None else None
    if version_problem is not None:
        problems.append(
            Problem(location="/attributes/schema_version", message=f"store has {version_problem}")
        )
        return problems
    problems += [Problem(location=loc, message=msg) for loc, msg in root_attribute_problems(attrs)]
    for path, meta in nodes.items():
        if "_unreadable" in meta:
            problems.append(
                Problem(
                    location=path or "/", message=f"unreadable zarr.json: {meta['_unreadable']}"
                )
            )

    # windows group
    wdims = {d.name: d for d in WINDOW_DIMENSIONS}
    wsizes: dict[str, tuple[int, str]] = {}
    declared_counts = attrs.get("counts")
    if isinstance(declared_counts, dict) and isinstance(declared_counts.get("windows"), int):
        # the root's count is the reference, so the array that disagrees is the one named
        wsizes["window"] = (declared_counts["windows"], "/attributes/counts.windows")
    if nodes.get(WINDOWS_GROUP, {}).get("node_type") != "group":
        problems.append(Problem(location=WINDOWS_GROUP, message="missing group"))
    else:
        for spec in WINDOW_ARRAYS:
            path = f"{WINDOWS_GROUP}/{spec.name}"
            if path not in nodes:
                problems.append(Problem(location=path, message="missing array"))
                continue
            problems += _check_array(spec, path, nodes[path], wdims, wsizes)
        counts = attrs.get("counts") or {}
        n_windows = wsizes.get("window", (None, ""))[0]
        if (
            isinstance(counts, dict)
            and "windows" in counts
            and n_windows is not None
            and counts["windows"] != n_windows
        ):
            problems.append(
                Problem(
                    location="/attributes/counts",
                    message=f"counts.windows = {counts['windows']} but windows/ has {n_windows}",
                )
            )

    # scenes
    declared = attrs.get("scenes") or []
    declared_names = [s.get("name") for s in declared if isinstance(s, dict)]
    present = {
        p.split("/")[1] for p in nodes if p.startswith(SCENES_GROUP + "/") and p.count("/") >= 1
    }
    for name in sorted(present):
        if name.endswith(PARTIAL_SUFFIX):
            problems.append(
                Problem(
                    location=f"{SCENES_GROUP}/{name}",
                    message="partially written scene (a run was interrupted); rerun dogm preprocess to resume",
                )
            )
        elif name not in declared_names:
            problems.append(
                Problem(
                    location=f"{SCENES_GROUP}/{name}",
                    message="scene not listed in the root attribute 'scenes'",
                )
            )
    sdims = {d.name: d for d in SCENE_DIMENSIONS}
    for entry in declared:
        scene_name = entry.get("name") if isinstance(entry, dict) else None
        if not isinstance(scene_name, str):
            problems.append(
                Problem(location="/attributes/scenes", message=f"entry without a name: {entry!r}")
            )
            continue
        name = scene_name
        gpath = f"{SCENES_GROUP}/{name}"
        group = nodes.get(gpath)
        if group is None:
            problems.append(
                Problem(
                    location=gpath,
                    message="scene missing (not processed or failed); rerun dogm preprocess",
                )
            )
            continue
        gattrs = group.get("attributes") or {}
        for key in SCENE_ATTRIBUTES:
            if key not in gattrs:
                problems.append(
                    Problem(location=f"{gpath}/attributes", message=f"missing attribute {key!r}")
                )
        if gattrs.get("complete") is not True:
            problems.append(Problem(location=gpath, message="scene not marked complete"))
        for key in ("window_start", "window_stop"):
            if key in gattrs and gattrs[key] != entry.get(key):
                problems.append(
                    Problem(
                        location=f"{gpath}/attributes/{key}",
                        message=f"{gattrs[key]} differs from the root's {entry.get(key)}",
                    )
                )
        ssizes: dict[str, tuple[int, str]] = {}
        for spec in SCENE_ARRAYS:
            path = f"{gpath}/{spec.name}"
            if path not in nodes:
                problems.append(Problem(location=path, message="missing array"))
                continue
            problems += _check_array(spec, path, nodes[path], sdims, ssizes)
        kf = ssizes.get("keyframe", (None, ""))[0]
        if kf is not None and entry.get("keyframes") is not None and kf != entry["keyframes"]:
            problems.append(
                Problem(
                    location=gpath,
                    message=f"{kf} keyframes stored, root lists {entry['keyframes']}",
                )
            )
    return problems


def check_window_completion(
    window_complete: NDArray[np.bool_], scenes: list[dict[str, Any]], committed: set[str]
) -> list[Problem]:
    """Windows are complete exactly when their scene committed."""
    problems: list[Problem] = []
    for entry in scenes:
        start, stop, name = int(entry["window_start"]), int(entry["window_stop"]), entry["name"]
        flags = window_complete[start:stop]
        if name in committed and not flags.all():
            bad = [start + int(i) for i in np.flatnonzero(~flags)[:5]]
            problems.append(
                Problem(
                    location=f"{WINDOWS_GROUP}/window_complete[{start}:{stop}]",
                    message=f"scene {name} committed but windows {bad} not complete; rerun dogm preprocess",
                )
            )
        if name not in committed and flags.any():
            problems.append(
                Problem(
                    location=f"{WINDOWS_GROUP}/window_complete[{start}:{stop}]",
                    message=f"windows of uncommitted scene {name} marked complete",
                )
            )
    return problems


def check_window_values(arrays: Mapping[str, NDArray[Any]], index: int) -> list[Problem]:
    """Value problems of one window given its arrays (leading ``window`` axis removed)."""
    problems: list[Problem] = []
    loc = f"{WINDOWS_GROUP}/{{}}[{index}]"
    tol = PROBABILITY_TOLERANCE
    inputs = np.asarray(arrays["inputs"], dtype=np.float32)
    if not np.isfinite(inputs).all():
        problems.append(Problem(location=loc.format("inputs"), message="non-finite values"))
    probs = inputs[:, [INPUT_CHANNELS.index(c) for c in INPUT_PROBABILITY_CHANNELS]]
    if probs.size and (probs.min() < -tol or probs.max() > 1 + tol):
        problems.append(
            Problem(
                location=loc.format("inputs"),
                message=f"probability channels outside [0, 1]: [{probs.min():.4f}, {probs.max():.4f}]",
            )
        )
    u, d, st = (INPUT_CHANNELS.index(c) for c in ("unknown", "dynamic", "static"))
    total = inputs[:, u] + inputs[:, d] + inputs[:, st]
    if total.size and total.max() > 1 + 3 * tol:
        problems.append(
            Problem(
                location=loc.format("inputs"),
                message=f"unknown + dynamic + static up to {total.max():.4f} > 1",
            )
        )
    vehicle = np.asarray(arrays["vehicle"], dtype=np.float32)
    if vehicle.size and (
        not np.isfinite(vehicle).all() or vehicle.min() < 0 or vehicle.max() > 1 + tol
    ):
        problems.append(Problem(location=loc.format("vehicle"), message="coverage outside [0, 1]"))
    flow = np.asarray(arrays["flow"], dtype=np.float32)
    valid = np.asarray(arrays["flow_valid"], dtype=bool)
    if not np.isfinite(flow).all():
        problems.append(Problem(location=loc.format("flow"), message="non-finite values"))
    if np.abs(flow * ~valid[:, None]).max(initial=0.0) > 0:
        problems.append(
            Problem(location=loc.format("flow"), message="non-zero flow where flow_valid is false")
        )
    if (valid & ~(vehicle[1:] > 0)).any():
        problems.append(
            Problem(
                location=loc.format("flow_valid"), message="valid flow on a cell without vehicle"
            )
        )
    instance = np.asarray(arrays["instance"])
    if instance.size and (instance.min() < 0 or instance.max() >= MAX_INSTANCES):
        problems.append(
            Problem(location=loc.format("instance"), message=f"ids outside [0, {MAX_INSTANCES})")
        )
    elif (instance > 0).any() and (vehicle[instance > 0] < POSITIVE_COVERAGE - tol).any():
        problems.append(
            Problem(
                location=loc.format("instance"),
                message=f"instance id on a cell with coverage < {POSITIVE_COVERAGE}",
            )
        )
    tokens = np.asarray(arrays["instance_token"], dtype=object)
    dynamic = np.asarray(arrays["instance_dynamic"], dtype=bool)
    if tokens.size and tokens[0] != "":
        problems.append(
            Problem(
                location=loc.format("instance_token"),
                message="slot 0 must be empty (0 = no vehicle)",
            )
        )
    used = np.unique(instance[instance > 0]) if instance.size else np.zeros(0, np.int64)
    if used.size and used.max() < tokens.size:
        missing = [int(i) for i in used if tokens[int(i)] == ""]
        if missing:
            problems.append(
                Problem(
                    location=loc.format("instance_token"),
                    message=f"ids {missing[:5]} used without a token",
                )
            )
    if dynamic.size and dynamic[0]:
        problems.append(
            Problem(location=loc.format("instance_dynamic"), message="slot 0 marked dynamic")
        )
    return problems
