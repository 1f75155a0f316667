"""Read-only views of a store: validation against schema v1 and a summary."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import zarr

from data_schemas import v1
from dogm_pipeline.errors import StoreError
from dogm_pipeline.storage.zarr_store import read_root_attributes

_VALUE_ARRAYS = (
    "inputs",
    "vehicle",
    "flow",
    "flow_valid",
    "instance",
    "instance_token",
    "instance_dynamic",
)


def validate_store(path: Path, *, max_windows: int | None = None) -> list[v1.Problem]:
    """Every problem of the store at ``path`` against schema v1, each with its location.

    Checks the metadata of every node, that windows are complete exactly where their scene
    committed, and the values of the complete windows (the first ``max_windows`` when given).
    """
    path = Path(path)
    try:
        nodes = v1.read_local_metadata(path)
    except FileNotFoundError as exc:
        return [v1.Problem(location=str(path), message=str(exc))]
    problems = v1.validate_metadata(nodes)
    if any(p.location in ("/", "/attributes/schema_version") for p in problems):
        return problems
    attrs = nodes[""].get("attributes") or {}
    scenes = [s for s in attrs.get("scenes") or [] if isinstance(s, dict) and "window_start" in s]
    committed = {
        s["name"]
        for s in scenes
        if (nodes.get(f"{v1.SCENES_GROUP}/{s['name']}", {}).get("attributes") or {}).get("complete")
        is True
    }
    try:
        group = zarr.open_group(str(path / v1.WINDOWS_GROUP), mode="r")
        flags = np.asarray(group["window_complete"][:], dtype=bool)  # type: ignore[index]
    except Exception as exc:
        problems.append(
            v1.Problem(location=f"{v1.WINDOWS_GROUP}/window_complete", message=f"unreadable: {exc}")
        )
        return problems
    problems += v1.check_window_completion(flags, scenes, committed)
    indices = np.flatnonzero(flags)
    if max_windows is not None:
        indices = indices[:max_windows]
    arrays = {n: group[n] for n in _VALUE_ARRAYS}
    for i in indices:
        try:
            values = {n: np.asarray(a[int(i)]) for n, a in arrays.items()}  # type: ignore[index]
        except Exception as exc:
            problems.append(
                v1.Problem(
                    location=f"{v1.WINDOWS_GROUP}[{int(i)}]", message=f"unreadable chunk: {exc}"
                )
            )
            continue
        problems += v1.check_window_values(values, int(i))
    return problems


def _dir_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def summarize_store(path: Path) -> dict[str, Any]:
    """A JSON-ready summary: source, schema, counts, complete windows per split, sizes on disk.

    Raises:
        StoreError: no store at ``path``.
    """
    path = Path(path)
    attrs = read_root_attributes(path)
    try:
        group = zarr.open_group(str(path / v1.WINDOWS_GROUP), mode="r")
        flags = np.asarray(group["window_complete"][:], dtype=bool)  # type: ignore[index]
        splits = np.asarray(group["split"][:], dtype=object)  # type: ignore[index]
    except Exception as exc:
        raise StoreError(
            f"{path}: windows group unreadable ({exc}); run dogm validate {path}"
        ) from None
    complete_per_split: dict[str, int] = {}
    for s in sorted(set(splits.tolist())):
        complete_per_split[str(s)] = int((flags & (splits == s)).sum())
    scenes = attrs.get("scenes") or []
    committed = [
        s["name"] for s in scenes if (path / v1.SCENES_GROUP / s["name"] / "zarr.json").is_file()
    ]
    windows_bytes = _dir_bytes(path / v1.WINDOWS_GROUP)
    n_complete = int(flags.sum())
    return {
        "path": str(path),
        "schema_version": attrs.get("schema_version"),
        "source": attrs.get("source"),
        "code_version": attrs.get("code_version"),
        "scenes": len(scenes),
        "scenes_committed": len(committed),
        "windows": int(flags.size),
        "windows_complete": n_complete,
        "windows_complete_per_split": complete_per_split,
        "semantics": (attrs.get("config") or {}).get("semantics"),
        "flow_mode": ((attrs.get("config") or {}).get("ground_truth") or {}).get("flow_mode"),
        "bytes_total": _dir_bytes(path),
        "bytes_windows": windows_bytes,
        "bytes_per_window": windows_bytes / n_complete if n_complete else None,
        "last_run": attrs.get("last_run"),
    }
