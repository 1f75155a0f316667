"""Atomic replacement of the ground-truth arrays of a store (``dogm regen-flow``).

Protocol: new arrays are written in full under ``<store>/regen.partial/`` with the store's
own relative paths (``windows/flow``, ``scenes/<name>/vehicle``...); a killed run leaves the
store untouched and the staging is discarded on rerun. Then a journal
``<store>/regen.journal.json`` lists them, and each array directory is swapped in with
renames (old -> ``regen.old/``, new -> its place). A run killed during the swap finds the
journal and completes it before anything else, so the store ends with either all old or
all new arrays.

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
from dogm_pipeline.storage.zarr_store import as_stored, create_array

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


def finish_interrupted_swap(path: Path) -> bool:
    """Complete a swap that a killed run left half done; True when there was one."""
    journal = path / JOURNAL
    if not journal.is_file():
        return False
    _swap(path, json.loads(journal.read_text())["arrays"])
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
        arr = group[name]
        assert isinstance(arr, zarr.Array)
        arr[index : index + 1] = as_stored(v1.window_array(name), values[name])[None]


def stage_scene(path: Path, scene: str, values: Mapping[str, Any]) -> None:
    """Stage a scene's recomputed ``vehicle``, ``instance`` and ``instance_token``."""
    group = zarr.open_group(str(path / STAGING / v1.SCENES_GROUP / scene), mode="w", zarr_format=3)
    for name in SCENE_GROUND_TRUTH_ARRAYS:
        spec = v1.scene_array(name)
        data = as_stored(spec, values[name])
        arr = create_array(group, spec, tuple(data.shape))
        if data.size:
            arr[...] = data


def _staged_arrays(path: Path) -> list[str]:
    staging = path / STAGING
    out = []
    for meta in sorted(staging.rglob("zarr.json")):
        if json.loads(meta.read_text()).get("node_type") == "array":
            out.append(meta.parent.relative_to(staging).as_posix())
    return out


def commit_staging(path: Path) -> None:
    """Journal, then swap every staged array into its place."""
    journal = path / JOURNAL
    tmp = journal.with_suffix(".tmp")
    tmp.write_text(json.dumps({"arrays": _staged_arrays(path)}))
    os.replace(tmp, journal)
    _swap(path, json.loads(journal.read_text())["arrays"])


def _swap(path: Path, rels: list[str]) -> None:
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
    (path / JOURNAL).unlink()
    shutil.rmtree(old, ignore_errors=True)
    shutil.rmtree(staging, ignore_errors=True)
