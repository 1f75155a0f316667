"""Validation of a store against schema v1: every problem with its location."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import zarr

from data_schemas import v1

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
