"""Checks of nuScenes table records: a malformed record becomes one DataRootError that names
its table, its token and the field, before any number from it reaches a stage.

- rotations are unit quaternions (w, x, y, z) and translations finite;
- every file a record names lies inside the dataroot (lexically: ``samples/`` may be a
  symbolic link to another disk, but a ``../`` or absolute filename is refused);
- a failed table load names the table (an unparsable one) or the record whose token link
  leads nowhere.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.errors import DataRootError
from dogm_pipeline.sensors.layout import TABLES

#: A rotation quaternion whose norm differs from 1 by more than this is an error (the tables
#: hold them normalised to ~1e-15).
QUATERNION_NORM_TOLERANCE = 1e-3


def checked_rotation(table: str, token: str, rotation: Any) -> NDArray[np.float64]:
    """(4,) float64 w, x, y, z of a record's ``rotation``, normalised.

    Raises:
        DataRootError: not 4 finite numbers, or a norm far from 1 (zero included).
    """
    try:
        q = np.asarray(rotation, dtype=np.float64)
    except (TypeError, ValueError):
        q = np.zeros(0)
    if q.shape != (4,) or not np.isfinite(q).all():
        raise DataRootError(
            f"{table} {token}: rotation {rotation!r} is not 4 finite numbers (w, x, y, z); "
            f"fix the record in {table}.json"
        )
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise DataRootError(
            f"{table} {token}: rotation {list(map(float, q))} is not a unit quaternion (norm "
            f"{norm:.6g}); fix the record in {table}.json"
        )
    return q / norm


def checked_vector(table: str, token: str, field: str, value: Any, size: int) -> NDArray[Any]:
    """(size,) float64 of a record's numeric field (e.g. ``translation``).

    Raises:
        DataRootError: not ``size`` finite numbers.
    """
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.shape != (size,) or not np.isfinite(v).all():
        raise DataRootError(
            f"{table} {token}: {field} {value!r} is not {size} finite numbers; fix the record "
            f"in {table}.json"
        )
    return v


def data_path(dataroot: Path, table: str, token: str, filename: Any) -> Path:
    """The file a record names, inside the dataroot.

    Raises:
        DataRootError: the filename is not a relative path that stays inside the dataroot.
    """
    if not isinstance(filename, str) or not filename:
        raise DataRootError(f"{table} {token}: filename {filename!r} is not a file name")
    joined = os.path.normpath(os.path.join(str(dataroot), filename))
    if os.path.isabs(filename) or not joined.startswith(str(dataroot) + os.sep):
        raise DataRootError(
            f"{table} {token}: filename {filename!r} lies outside the dataroot {dataroot}; "
            "every file a table names must be under it (fix the record)"
        )
    return Path(joined)


def unparsable_table(table_root: Path) -> tuple[str, str] | None:
    """The first table (in the devkit's load order) that is not valid JSON, with the error."""
    for table in TABLES:
        path = table_root / f"{table}.json"
        try:
            json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            return table, str(exc)
    return None


def references_to(table_root: Path, token: str, tables: Sequence[str] = TABLES) -> list[str]:
    """Where a token is referred to: ``table record field`` for each record field that holds
    it (read in the failure path only, to name a dangling link)."""
    found = []
    for table in tables:
        try:
            records = json.loads((table_root / f"{table}.json").read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        for rec in records if isinstance(records, list) else []:
            if not isinstance(rec, dict):
                continue
            for field, value in rec.items():
                if field != "token" and (
                    value == token or (isinstance(value, list) and token in value)
                ):
                    found.append(f"{table} {rec.get('token')} field {field}")
    return found


def dangling_reference_message(table_root: Path, token: str, table: str | None = None) -> str:
    """One line naming the records that refer to a token no table (or ``table``) holds."""
    refs = references_to(table_root, token)
    where = "; ".join(refs[:3]) + (f" (and {len(refs) - 3} more)" if len(refs) > 3 else "")
    target = f"{table} {token!r}" if table else f"token {token!r}"
    by = f", referred to by {where}" if refs else ""
    missing_in = f"{table}.json" if table else "any table"
    return (
        f"{target} is not in {missing_in} under {table_root}{by}; the tables are "
        "inconsistent, re-extract them"
    )
