"""Atomic replacement of the ground-truth arrays of ``windows/`` (``dogm regen-flow``).

Protocol: new arrays are written in full under ``<store>/regen.partial/`` (a killed run
leaves the store untouched and the staging is discarded on rerun); then a journal
``<store>/regen.journal.json`` is written and each array directory is swapped in with
renames (old -> ``regen.old/``, new -> ``windows/``). A run killed during the swap finds
the journal and completes it before anything else, so the store ends with either all old or
all new arrays.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from data_schemas import v1
from dogm_pipeline.storage.zarr_store import _create, _extra_window_attrs

#: The arrays that regen-flow recomputes.
GROUND_TRUTH_ARRAYS: tuple[str, ...] = (
    "vehicle",
    "flow",
    "flow_valid",
    "instance",
    "instance_dynamic",
    "instance_token",
)
STAGING = "regen.partial"
OLD = "regen.old"
JOURNAL = "regen.journal.json"


def finish_interrupted_swap(path: Path) -> bool:
    """Complete a swap that a killed run left half done; True when there was one."""
    journal = path / JOURNAL
    if not journal.is_file():
        return False
    names = json.loads(journal.read_text())["arrays"]
    _swap(path, names)
    return True


def begin_staging(path: Path, num_windows: int) -> zarr.Group:
    """A fresh staging group holding empty ground-truth arrays shaped like ``windows/``."""
    finish_interrupted_swap(path)
    staging = path / STAGING
    if staging.exists():
        shutil.rmtree(staging)
    group = zarr.open_group(str(staging), mode="w", zarr_format=3)
    sizes = {d.name: d.size for d in v1.WINDOW_DIMENSIONS}
    for name in GROUND_TRUTH_ARRAYS:
        spec = v1.window_array(name)
        shape = (num_windows,) + tuple(int(sizes[d] or 0) for d in spec.dims[1:])
        _create(group, spec, shape, _extra_window_attrs(name))
    return group


def write_staged(group: zarr.Group, index: int, values: dict[str, Any]) -> None:
    """Write one window's ground-truth arrays into the staging group."""
    for name in GROUND_TRUTH_ARRAYS:
        arr = group[name]
        assert isinstance(arr, zarr.Array)
        spec = v1.window_array(name)
        data = (
            values[name] if spec.dtype == "string" else np.asarray(values[name]).astype(spec.dtype)
        )
        arr[index : index + 1] = data[None]


def commit_staging(path: Path) -> None:
    """Journal, then swap every staged array into ``windows/``."""
    journal = path / JOURNAL
    tmp = journal.with_suffix(".tmp")
    tmp.write_text(json.dumps({"arrays": list(GROUND_TRUTH_ARRAYS)}))
    os.replace(tmp, journal)
    _swap(path, list(GROUND_TRUTH_ARRAYS))


def _swap(path: Path, names: list[str]) -> None:
    staging, old, windows = path / STAGING, path / OLD, path / v1.WINDOWS_GROUP
    old.mkdir(exist_ok=True)
    for name in names:
        new_dir = staging / name
        if not new_dir.exists():
            continue  # swapped by the interrupted run
        if (windows / name).exists():
            if (old / name).exists():
                shutil.rmtree(old / name)
            os.replace(windows / name, old / name)
        os.replace(new_dir, windows / name)
    (path / JOURNAL).unlink()
    shutil.rmtree(old, ignore_errors=True)
    shutil.rmtree(staging, ignore_errors=True)
