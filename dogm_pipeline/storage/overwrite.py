"""Where a store may be written, and what ``--overwrite`` may remove.

A store is never written at, above or inside the dataroot, so the input stays untouched;
``--overwrite`` removes only a folder that is a dogm-flow store: a zarr v3 root group whose
attributes hold a ``schema_version`` (of any version), with nothing in it but what a store
holds. Anything else is refused, naming what is there.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from data_schemas import v1
from dogm_pipeline.errors import StoreError
from dogm_pipeline.storage.regen import JOURNAL, JOURNAL_TMP, OLD, STAGING

#: The top-level entries a store may hold (its groups, regen-flow's staging and journal).
STORE_ENTRIES: frozenset[str] = frozenset(
    {"zarr.json", v1.WINDOWS_GROUP, v1.SCENES_GROUP, STAGING, OLD, JOURNAL, JOURNAL_TMP}
)
#: zarr writes every file through ``<name>.<uuid hex>.partial``; a kill can leave one behind.
_ZARR_TEMPORARY = re.compile(r"^zarr\.json\.[0-9a-f]+\.partial$")
#: Entries named when a folder is refused.
_LISTED = 5


def _listing(names: list[str]) -> str:
    shown = ", ".join(names[:_LISTED])
    return shown + (f" and {len(names) - _LISTED} more" if len(names) > _LISTED else "")


def check_out_path(out: Path, dataroot: Path) -> None:
    """Refuse a store path that is the dataroot, lies inside it or contains it.

    Raises:
        StoreError: naming both paths.
    """
    store, root = Path(out).expanduser().resolve(), Path(dataroot).expanduser().resolve()
    if store == root:
        relation = "is the dataroot"
    elif root in store.parents:
        relation = f"lies inside the dataroot {root}"
    elif store in root.parents:
        relation = f"contains the dataroot {root}"
    else:
        return
    raise StoreError(
        f"--out {out} {relation}: a store is never written there (the dataroot is input "
        "only); choose an --out outside it"
    )


def is_empty_folder(path: Path) -> bool:
    """``path`` is a folder with nothing in it (a store may be created there)."""
    return path.is_dir() and not any(path.iterdir())


def _entries(path: Path) -> list[str]:
    return sorted(p.name + ("/" if p.is_dir() else "") for p in path.iterdir())


def not_a_store(path: Path) -> str | None:
    """Why the existing ``path`` cannot be a store at all (a file, no zarr.json), or None."""
    if not path.is_dir():
        return "it is a file, not a store folder"
    if not (path / "zarr.json").is_file():
        names = _entries(path)
        return f"it has no zarr.json and holds {len(names)} entries: {_listing(names)}"
    return None


def removal_problem(path: Path) -> str | None:
    """Why ``path`` is not a dogm-flow store that ``--overwrite`` may remove (None: it is)."""
    if path.is_symlink():
        return f"it is a symbolic link (to {path.resolve()})"
    problem = not_a_store(path)
    if problem is not None:
        return problem
    names = _entries(path)
    meta = path / "zarr.json"
    try:
        doc = json.loads(meta.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return f"its zarr.json is unreadable ({exc})"
    attrs = doc.get("attributes") if isinstance(doc, dict) else None
    if not (
        isinstance(doc, dict)
        and doc.get("node_type") == "group"
        and isinstance(attrs, dict)
        and "schema_version" in attrs
    ):
        return "its zarr.json is not the root of a dogm-flow store (no schema_version attribute)"
    others = [
        n for n in names if n.rstrip("/") not in STORE_ENTRIES and not _ZARR_TEMPORARY.match(n)
    ]
    if others:
        return f"it also holds entries no store has: {_listing(others)}"
    return None


def check_overwrite(out: Path, dataroot: Path) -> None:
    """Refuse ``--overwrite`` of anything but a dogm-flow store away from the dataroot.

    Raises:
        StoreError: naming the path and what was found there.
    """
    check_out_path(out, dataroot)
    problem = removal_problem(Path(out))
    if problem is not None:
        raise StoreError(
            f"--overwrite refused: {out} is not a dogm-flow store ({problem}); --overwrite "
            "replaces only a store made by dogm preprocess. Remove it yourself if you mean "
            "to, or choose another --out"
        )
