"""Atomic replacement of the ground-truth arrays of a store (``dogm regen-flow``).

Protocol: new arrays are written in full under ``<store>/regen.partial/`` with the store's
own relative paths (``windows/flow``, ``scenes/<name>/vehicle``...); a killed run leaves the
store untouched and the staging is discarded on rerun. Then a journal
``<store>/regen.journal.json`` lists them, and each array directory is swapped in with
renames (old -> ``regen.old/``, new -> its place). A run killed during the swap finds the
journal and completes it before anything else, so the store ends with either all old or
all new arrays. The journal also holds what must change with the arrays (the chunk
checksums of the swapped arrays, the root config), applied after the renames and before the
journal goes, so that they never disagree with the arrays.

The staging may be written by many processes at once (one scene each, every window its own
chunk); only the process that began it commits. Its ``run_id`` attribute names the run that
owns it: a writer of another run (a task that outlived its client on a shared cluster) is
refused instead of mixing its arrays into a newer staging.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import zarr

from data_schemas import v1
from dogm_pipeline.errors import StoreError
from dogm_pipeline.storage.zarr_store import (
    as_stored,
    create_array,
    update_root_attributes,
    writable_array,
    write_scene_array,
)

#: The window arrays that regen-flow recomputes.
GROUND_TRUTH_ARRAYS: tuple[str, ...] = (
    "vehicle",
    "flow",
    "flow_valid",
    "instance",
    "instance_dynamic",
    "instance_token",
)
#: The scene arrays that regen-flow recomputes.
SCENE_GROUND_TRUTH_ARRAYS: tuple[str, ...] = ("vehicle", "instance", "instance_token")
STAGING = "regen.partial"
OLD = "regen.old"
JOURNAL = "regen.journal.json"
#: the journal while it is written (renamed to JOURNAL when complete)
JOURNAL_TMP = "regen.journal.tmp"


def finish_interrupted_swap(path: Path) -> bool:
    """Complete a swap that a killed run left half done; True when there was one."""
    journal = path / JOURNAL
    if not journal.is_file():
        return False
    _swap(path, json.loads(journal.read_text()))
    return True


def begin_staging(path: Path, num_windows: int, run_id: str = "") -> zarr.Group:
    """A fresh staging ``windows`` group holding empty ground-truth arrays, owned by
    ``run_id``."""
    finish_interrupted_swap(path)
    staging = path / STAGING
    if staging.exists():
        shutil.rmtree(staging)
    root = zarr.open_group(str(staging), mode="w", zarr_format=3, attributes={"run_id": run_id})
    group = root.create_group(v1.WINDOWS_GROUP)
    sizes = {d.name: d.size for d in v1.WINDOW_DIMENSIONS}
    for name in GROUND_TRUTH_ARRAYS:
        spec = v1.window_array(name)
        shape = (num_windows,) + tuple(int(sizes[d] or 0) for d in spec.dims[1:])
        create_array(group, spec, shape)
    return group


def check_staging_owner(path: Path, run_id: str) -> None:
    """Raise unless the staging of ``path`` exists and belongs to run ``run_id``.

    Raises:
        StoreError: no staging, or another run's (this run was superseded: nothing to do).
    """
    meta = path / STAGING / "zarr.json"
    try:
        owner = (json.loads(meta.read_text()).get("attributes") or {}).get("run_id")
    except (OSError, json.JSONDecodeError):
        owner = None
    if owner != run_id:
        raise StoreError(
            f"the regen-flow staging of {path} belongs to another run ({owner!r}, not "
            f"{run_id!r}): this task outlived its run; rerun regen-flow"
        )


def open_staging(path: Path, run_id: str) -> zarr.Group:
    """The staging ``windows`` group of run ``run_id`` (for the scene tasks).

    Raises:
        StoreError: the staging belongs to another run (:func:`check_staging_owner`).
    """
    check_staging_owner(path, run_id)
    return zarr.open_group(str(path / STAGING / v1.WINDOWS_GROUP), mode="r+")


def write_staged(group: zarr.Group, index: int, values: Mapping[str, Any]) -> None:
    """Write one window's ground-truth arrays into the staging group."""
    for name in GROUND_TRUTH_ARRAYS:
        arr = writable_array(group, name)
        arr[index : index + 1] = as_stored(v1.window_array(name), values[name])[None]


def stage_scene(path: Path, scene: str, values: Mapping[str, Any]) -> None:
    """Stage a scene's recomputed ``vehicle``, ``instance`` and ``instance_token``."""
    group = zarr.open_group(str(path / STAGING / v1.SCENES_GROUP / scene), mode="w", zarr_format=3)
    for name in SCENE_GROUND_TRUTH_ARRAYS:
        write_scene_array(group, v1.scene_array(name), values[name])


def _staged_arrays(path: Path) -> list[str]:
    staging = path / STAGING
    out = []
    for meta in sorted(staging.rglob("zarr.json")):
        if json.loads(meta.read_text()).get("node_type") == "array":
            out.append(meta.parent.relative_to(staging).as_posix())
    return out


def staged_checksums(path: Path, entry: v1.SceneEntry) -> dict[str, dict[str, list[int]]]:
    """The CRC32 of the staged chunks of a scene, as the part of its ``chunk_crc32`` record
    that the swap replaces (every window of the scene must be staged).

    Raises:
        StoreError: a window of the scene was not staged (its scene is not finished).
    """
    staging = path / STAGING
    windows: dict[str, list[int]] = {}
    for name in GROUND_TRUTH_ARRAYS:
        ndim = len(v1.window_array(name).dims)
        crcs = []
        for w in range(entry.window_start, entry.window_stop):
            crc = v1.file_crc32(staging / v1.WINDOWS_GROUP / name / v1.window_chunk_key(w, ndim))
            if crc is None:
                raise StoreError(
                    f"window {w} of scene {entry.name} was not regenerated (not complete); "
                    "rerun dogm preprocess to finish the scene, then dogm regen-flow"
                )
            crcs.append(crc)
        windows[name] = crcs
    scene: dict[str, list[int]] = {}
    for name in SCENE_GROUND_TRUTH_ARRAYS:
        array_dir = staging / v1.SCENES_GROUP / entry.name / name
        meta = json.loads((array_dir / "zarr.json").read_text())
        chunks = meta["chunk_grid"]["configuration"]["chunk_shape"]
        scene[name] = []
        for index in v1.chunk_indices(meta["shape"], chunks):
            crc = v1.file_crc32(array_dir / v1.chunk_key(index))
            if crc is None:
                raise StoreError(f"chunk {array_dir / v1.chunk_key(index)} was not staged")
            scene[name].append(crc)
    return {"windows": windows, "scene": scene}


def commit_staging(
    path: Path,
    *,
    checksums: Mapping[str, Mapping[str, Any]] | None = None,
    root_attributes: Mapping[str, Any] | None = None,
) -> None:
    """Journal, then swap every staged array into its place.

    Args:
        path: the store.
        checksums: per scene, the part of its ``chunk_crc32`` record that the new arrays
            replace (:func:`staged_checksums`); scenes without a record keep none.
        root_attributes: root attributes to merge in with the swap (e.g. the new config).
    """
    journal = path / JOURNAL
    tmp = path / JOURNAL_TMP
    doc = {
        "arrays": _staged_arrays(path),
        "checksums": dict(checksums or {}),
        "root_attributes": dict(root_attributes or {}),
    }
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, journal)
    _swap(path, json.loads(journal.read_text()))


def _update_checksums(path: Path, checksums: Mapping[str, Mapping[str, Any]]) -> None:
    for scene, new in checksums.items():
        group = zarr.open_group(str(path / v1.SCENES_GROUP / scene), mode="r+")
        record = group.attrs.get(v1.CHECKSUM_ATTRIBUTE)
        if not isinstance(record, dict):
            continue  # a scene without a record keeps none
        merged = {part: {**record.get(part, {}), **new.get(part, {})} for part in record}
        group.attrs.update({v1.CHECKSUM_ATTRIBUTE: merged})


def _swap(path: Path, journal: Mapping[str, Any]) -> None:
    rels: list[str] = journal["arrays"]
    staging, old = path / STAGING, path / OLD
    for rel in rels:
        new_dir, target, backup = staging / rel, path / rel, old / rel
        if not new_dir.exists():
            continue  # swapped by the interrupted run
        if target.exists():
            if backup.exists():
                shutil.rmtree(backup)
            backup.parent.mkdir(parents=True, exist_ok=True)
            os.replace(target, backup)
        os.replace(new_dir, target)
    _update_checksums(path, journal.get("checksums") or {})
    if journal.get("root_attributes"):
        update_root_attributes(path, journal["root_attributes"])
    (path / JOURNAL).unlink()
    shutil.rmtree(old, ignore_errors=True)
    shutil.rmtree(staging, ignore_errors=True)
