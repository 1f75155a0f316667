"""Opening a schema-v1 store: the one place that checks what a path holds and its version.

Stdlib only: the root ``zarr.json`` is JSON, so every reader (the pipeline's storage, the
validator, the predictor) opens a store here without importing zarr.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from data_schemas.errors import StoreError
from data_schemas.v1.arrays import SCENES_GROUP, SCHEMA_VERSION, WINDOWS_GROUP
from data_schemas.v1.attributes import RootAttributes, parse_root_attributes

METADATA_FILE = "zarr.json"


@dataclass(frozen=True)
class Store:
    """An opened store: its path and typed root attributes (a snapshot taken at opening)."""

    path: Path
    attributes: RootAttributes

    def window_array_dir(self, name: str) -> Path:
        """Folder of ``windows/<name>``."""
        return self.path / WINDOWS_GROUP / name

    def scene_dir(self, name: str) -> Path:
        """Folder of the committed group ``scenes/<name>``."""
        return self.path / SCENES_GROUP / name

    def scene_attributes(self, name: str) -> dict[str, Any]:
        """Attributes of the group ``scenes/<name>`` ({} when it is absent or unreadable:
        the scene is then not committed)."""
        try:
            doc = json.loads((self.scene_dir(name) / METADATA_FILE).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return {}
        attrs = doc.get("attributes") if isinstance(doc, dict) else None
        return attrs if isinstance(attrs, dict) else {}


def read_root_metadata(path: Path | str) -> dict[str, Any]:
    """The root ``zarr.json`` document of a store.

    Raises:
        StoreError: no such file, unreadable, not JSON or not a zarr v3 group.
    """
    meta = Path(path) / METADATA_FILE
    if not Path(path).exists():
        raise StoreError(f"{path} does not exist; check the path or run dogm preprocess")
    if not meta.is_file():
        raise StoreError(
            f"{path} is not a dogm-flow store (no {METADATA_FILE}); check the path or run dogm preprocess"
        )
    try:
        doc = json.loads(meta.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StoreError(
            f"{meta} is unreadable ({exc}); remove the store and preprocess again"
        ) from None
    if not isinstance(doc, dict) or doc.get("node_type") != "group" or doc.get("zarr_format") != 3:
        raise StoreError(f"{meta} is not the root group of a zarr v3 store; check the path")
    return doc


def schema_version_problem(found: Any) -> str | None:
    """What is wrong with a store's ``schema_version`` attribute, or None when it is this one."""
    if str(found) == SCHEMA_VERSION:
        return None
    return (
        f"schema version {found!r}; this code reads and writes {SCHEMA_VERSION!r} "
        "(preprocess it again, or use the dogm-flow release that wrote it)"
    )


def check_schema_version(found: Any, where: str) -> None:
    """Raises StoreError unless ``found`` is this schema's version."""
    problem = schema_version_problem(found)
    if problem is not None:
        raise StoreError(f"{where} has {problem}")


def open_store(path: Path | str) -> Store:
    """Open the store at ``path``: its version checked, its root attributes typed.

    Raises:
        StoreError: not a store, another schema version, or malformed root attributes.
    """
    path = Path(path)
    attrs = read_root_metadata(path).get("attributes") or {}
    check_schema_version(attrs.get("schema_version"), f"store {path}")
    return Store(path=path, attributes=parse_root_attributes(attrs, where=f"store {path}"))
