"""A summary of a store: source, schema, counts, complete windows per split, sizes on disk."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import zarr

from data_schemas import v1
from dogm_pipeline.errors import StoreError


def _dir_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def summarize_store(path: Path) -> dict[str, Any]:
    """A JSON-ready summary: source, schema, counts, complete windows per split, sizes on disk.

    Raises:
        StoreError: no store at ``path``.
    """
    path = Path(path)
    attrs = v1.open_store(path).attributes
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
    committed = [
        s.name for s in attrs.scenes if (path / v1.SCENES_GROUP / s.name / "zarr.json").is_file()
    ]
    windows_bytes = _dir_bytes(path / v1.WINDOWS_GROUP)
    n_complete = int(flags.sum())
    return {
        "path": str(path),
        "schema_version": attrs.schema_version,
        "source": {"dataroot": attrs.source.dataroot, "version": attrs.source.version},
        "code_version": attrs.code_version,
        "scenes": len(attrs.scenes),
        "scenes_committed": len(committed),
        "windows": int(flags.size),
        "windows_complete": n_complete,
        "windows_complete_per_split": complete_per_split,
        "semantics": attrs.semantics,
        "semantics_label": v1.semantics_label(attrs.semantics),
        "semantics_model": attrs.semantics_model,
        "flow_mode": attrs.ground_truth.flow_mode,
        "bytes_total": _dir_bytes(path),
        "bytes_windows": windows_bytes,
        "bytes_per_window": windows_bytes / n_complete if n_complete else None,
        "last_run": attrs.last_run,
    }
