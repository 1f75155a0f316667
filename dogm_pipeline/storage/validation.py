"""Validation of a store against schema v1: every problem with its location.

``validate_store`` checks the metadata of every node, operations a crash left half done,
that windows are complete exactly where their scene committed, that every chunk a
committed scene recorded is there (with ``deep``: read back, its CRC32 compared), and the
values of the complete windows.
"""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from data_schemas import v1
from dogm_pipeline.errors import StoreError
from dogm_pipeline.storage.regen import JOURNAL, STAGING
from dogm_pipeline.storage.zarr_store import CREATING_SUFFIX

_VALUE_ARRAYS = (
    "inputs",
    "vehicle",
    "flow",
    "flow_valid",
    "instance",
    "instance_token",
    "instance_dynamic",
)
#: Problems at these locations mean the rest cannot be checked.
_FATAL_LOCATIONS = ("zarr.json", "/attributes/schema_version")


def _missing_store(path: Path, exc: Exception) -> list[v1.Problem]:
    creating = path.with_name(path.name + CREATING_SUFFIX)
    if creating.exists():
        return [
            v1.Problem(
                location=str(path),
                message=f"no store: its creation was interrupted ({creating} is left); rerun "
                "dogm preprocess",
            )
        ]
    if path.is_file():
        return [v1.Problem(location=str(path), message="is a file, not a store folder")]
    if not path.exists():
        return [
            v1.Problem(
                location=str(path),
                message="does not exist; check the path, or make it with dogm preprocess",
            )
        ]
    return [v1.Problem(location=str(path), message=str(exc))]


def _interrupted_operations(path: Path) -> list[v1.Problem]:
    problems = []
    if (path / JOURNAL).is_file():
        problems.append(
            v1.Problem(
                location=JOURNAL,
                message="dogm regen-flow was interrupted while swapping arrays in: some "
                "ground-truth arrays are new, some old; rerun dogm regen-flow (it completes "
                "the swap first)",
            )
        )
    elif (path / STAGING).exists():
        problems.append(
            v1.Problem(
                location=STAGING,
                message="staging of an interrupted dogm regen-flow (the store's arrays are "
                "untouched); the next dogm regen-flow removes it",
                severity=v1.NOTE,
            )
        )
    return problems


def _committed(nodes: dict[str, dict[str, Any]], entries: list[v1.SceneEntry]) -> dict[str, Any]:
    """The attributes of each committed scene group, by scene name."""
    out = {}
    for e in entries:
        attrs = nodes.get(f"{v1.SCENES_GROUP}/{e.name}", {}).get("attributes") or {}
        if attrs.get("complete") is True:
            out[e.name] = attrs
    return out


def _entries(attrs: dict[str, Any]) -> list[v1.SceneEntry]:
    entries = []
    for raw in attrs.get("scenes") or []:
        if isinstance(raw, dict):
            try:
                entries.append(v1.SceneEntry.from_json(raw))
            except StoreError:  # reported by the metadata checks
                continue
    return entries


def _decode_problems(path: Path, entry: v1.SceneEntry, skip: Collection[str]) -> list[v1.Problem]:
    """Chunks of a scene without a checksum record that zarr cannot decode."""
    problems = []
    root = zarr.open_group(str(path), mode="r")
    for name in v1.CHECKSUMMED_WINDOW_ARRAYS:
        if f"{v1.WINDOWS_GROUP}/{name}" in skip:
            continue
        arr = root[f"{v1.WINDOWS_GROUP}/{name}"]
        for w in range(entry.window_start, entry.window_stop):
            try:
                arr[w]  # type: ignore[index]
            except Exception as exc:  # any decode failure is the finding
                problems.append(_unreadable(f"{v1.WINDOWS_GROUP}/{name}[{w}]", entry, exc))
    for spec in v1.SCENE_ARRAYS:
        if f"{v1.SCENES_GROUP}/*/{spec.name}" in skip:
            continue
        arr = root[f"{v1.SCENES_GROUP}/{entry.name}/{spec.name}"]
        assert isinstance(arr, zarr.Array)
        chunks = arr.chunks
        for index in v1.chunk_indices(arr.shape, chunks):
            region = tuple(slice(i * c, (i + 1) * c) for i, c in zip(index, chunks, strict=True))
            try:
                arr[region]
            except Exception as exc:
                where = f"{v1.SCENES_GROUP}/{entry.name}/{spec.name}[{index[0]}]"
                problems.append(_unreadable(where, entry, exc))
    return problems


def _unreadable(where: str, entry: v1.SceneEntry, exc: Exception) -> v1.Problem:
    reason = str(exc) or type(exc).__name__
    return v1.Problem(location=where, message=f"unreadable chunk of scene {entry.name}: {reason}")


def integrity_problems(
    path: Path,
    *,
    read: bool = True,
    nodes: dict[str, dict[str, Any]] | None = None,
    skip: Collection[str] = (),
) -> list[v1.Problem]:
    """Chunk problems of every committed scene (and notes for scenes without checksums).

    Args:
        path: the store.
        read: read every chunk (CRC32 compared; scenes without a record are decoded);
            else check only that every recorded chunk exists.
        nodes: the store's metadata (:func:`data_schemas.v1.read_local_metadata`), when read.
        skip: arrays not to check, ``windows/<array>`` or ``scenes/*/<array>``.
    """
    nodes = nodes if nodes is not None else v1.read_local_metadata(path)
    entries = _entries(nodes[""].get("attributes") or {})
    committed = _committed(nodes, entries)
    problems: list[v1.Problem] = []
    for entry in entries:
        if entry.name not in committed:
            continue
        attrs = committed[entry.name]
        problems += v1.scene_integrity_problems(path, entry, attrs, read=read, skip=skip)
        if read and v1.CHECKSUM_ATTRIBUTE not in attrs:
            problems += _decode_problems(path, entry, skip)
    return problems


def _window_values(
    group: zarr.Group, names: list[str], index: int, scene: str
) -> tuple[dict[str, Any], list[v1.Problem]]:
    values, problems = {}, []
    for name in names:
        try:
            values[name] = np.asarray(group[name][index])  # type: ignore[index]
        except Exception as exc:  # any decode failure is the finding
            key = v1.window_chunk_key(index, len(v1.window_array(name).dims))
            problems.append(
                v1.Problem(
                    location=f"{v1.WINDOWS_GROUP}/{name}[{index}]",
                    message=f"unreadable chunk {key} (window {index} of scene {scene}): "
                    f"{str(exc) or type(exc).__name__}",
                )
            )
    return values, problems


def validate_store(
    path: Path, *, max_windows: int | None = None, deep: bool = False
) -> list[v1.Problem]:
    """Every problem of the store at ``path`` against schema v1, each with its location.

    Args:
        path: the store.
        max_windows: check the values of at most this many complete windows.
        deep: read every chunk of every committed scene and compare its CRC32 with the one
            recorded at its commit (scenes without a record: decode every chunk).

    Returns:
        Errors and notes (``Problem.severity``); the store is valid when none is an error.
    """
    path = Path(path)
    try:
        nodes = v1.read_local_metadata(path)
    except FileNotFoundError as exc:
        return _missing_store(path, exc)
    problems = v1.validate_metadata(nodes)
    if any(p.location in _FATAL_LOCATIONS for p in problems):
        return problems
    problems += _interrupted_operations(path)
    attrs = nodes[""].get("attributes") or {}
    entries = _entries(attrs)
    committed = set(_committed(nodes, entries))
    broken = {p.location for p in problems}
    try:
        group = zarr.open_group(str(path / v1.WINDOWS_GROUP), mode="r")
        flags = np.asarray(group["window_complete"][:], dtype=bool)  # type: ignore[index]
    except Exception as exc:
        problems.append(
            v1.Problem(location=f"{v1.WINDOWS_GROUP}/window_complete", message=f"unreadable: {exc}")
        )
        return problems
    problems += v1.check_window_completion(flags, [e.to_json() for e in entries], committed)
    problems += integrity_problems(path, read=deep, nodes=nodes)
    # arrays whose metadata is wrong are reported above; their values are not read
    names = [n for n in _VALUE_ARRAYS if f"{v1.WINDOWS_GROUP}/{n}" not in broken]
    scene_of = {w: e.name for e in entries for w in range(e.window_start, e.window_stop)}
    indices = np.flatnonzero(flags)
    if max_windows is not None:
        indices = indices[:max_windows]
    for i in indices:
        index = int(i)
        values, unreadable = _window_values(group, names, index, scene_of.get(index, "?"))
        problems += unreadable
        if not unreadable and len(values) == len(_VALUE_ARRAYS):
            problems += v1.check_window_values(values, index)
    return problems
