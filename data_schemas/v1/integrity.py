"""Chunk checksums of committed scenes: the record a writer makes and the check of a store.

When a scene commits, the writer records the CRC32 (``zlib.crc32``) of every chunk file of
its windows (every ``windows/`` array but ``window_complete``, which the commit itself sets)
and of its scene group, in the optional scene attribute ``chunk_crc32``::

    {"windows": {"inputs": [crc of window window_start, ..., of window window_stop - 1], ...},
     "scene": {"states": [crc of each chunk, C order of the chunk grid], ...}}

Every chunk of a committed scene is written (all-fill chunks too), so a chunk that is listed
and absent is missing, and one whose CRC differs is corrupt. Stores written before the record
existed have none; their missing chunks read as the fill value and cannot be told from an
all-fill chunk. zlib's CRC32 is in the standard library, so every reader can check a chunk
without zarr.
"""

from __future__ import annotations

import itertools
import json
import math
import zlib
from collections.abc import Collection, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from data_schemas.v1.arrays import (
    CHECKSUM_ATTRIBUTE,
    SCENE_ARRAYS,
    SCENES_GROUP,
    WINDOW_ARRAYS,
    WINDOWS_GROUP,
)
from data_schemas.v1.attributes import SceneEntry
from data_schemas.v1.codecs import chunk_key
from data_schemas.v1.validate import NOTE, Problem

#: The window arrays whose chunks a scene's record lists.
CHECKSUMMED_WINDOW_ARRAYS: tuple[str, ...] = tuple(
    s.name for s in WINDOW_ARRAYS if s.name != "window_complete"
)
#: Bytes read at a time when checksumming a chunk file.
_READ_BLOCK = 1 << 20


def file_crc32(path: Path) -> int | None:
    """CRC32 of a file's bytes, or None when there is no such file."""
    crc = 0
    try:
        with open(path, "rb") as fh:
            while block := fh.read(_READ_BLOCK):
                crc = zlib.crc32(block, crc)
    except FileNotFoundError:
        return None
    return crc


def chunk_indices(shape: Sequence[int], chunk_shape: Sequence[int]) -> Iterator[tuple[int, ...]]:
    """Every chunk index of a regular chunk grid in C order (none for an empty array)."""
    if any(int(s) == 0 for s in shape):
        return iter(())
    counts = [math.ceil(int(s) / max(int(c), 1)) for s, c in zip(shape, chunk_shape, strict=True)]
    return itertools.product(*(range(n) for n in counts))


def window_chunk_key(window: int, ndim: int) -> str:
    """Chunk key of window ``window`` of a ``windows/`` array of ``ndim`` dims (one per window)."""
    return chunk_key((window, *(0 for _ in range(ndim - 1))))


def _array_grid(array_dir: Path) -> tuple[list[int], list[int]]:
    meta = json.loads((array_dir / "zarr.json").read_text())
    shape = [int(s) for s in meta["shape"]]
    chunks = [int(c) for c in meta["chunk_grid"]["configuration"]["chunk_shape"]]
    return shape, chunks


def scene_record(store: Path, entry: SceneEntry, group_dir: Path) -> dict[str, Any]:
    """The ``chunk_crc32`` record of a scene from the chunk files on disk.

    Args:
        store: the store's folder (its ``windows/`` chunks of the scene are read).
        entry: the scene's entry (its window range).
        group_dir: the scene group's folder (the staged ``<name>.partial`` before its commit).

    Raises:
        FileNotFoundError: a chunk that the writer must have written is absent.
    """
    windows: dict[str, list[int]] = {}
    for spec in WINDOW_ARRAYS:
        if spec.name not in CHECKSUMMED_WINDOW_ARRAYS:
            continue
        crcs = []
        for w in range(entry.window_start, entry.window_stop):
            path = store / WINDOWS_GROUP / spec.name / window_chunk_key(w, len(spec.dims))
            crc = file_crc32(path)
            if crc is None:
                raise FileNotFoundError(f"chunk {path} of scene {entry.name} was not written")
            crcs.append(crc)
        windows[spec.name] = crcs
    scene: dict[str, list[int]] = {}
    for spec in SCENE_ARRAYS:
        array_dir = group_dir / spec.name
        shape, chunks = _array_grid(array_dir)
        crcs = []
        for index in chunk_indices(shape, chunks):
            crc = file_crc32(array_dir / chunk_key(index))
            if crc is None:
                raise FileNotFoundError(
                    f"chunk {array_dir / chunk_key(index)} of scene {entry.name} was not written"
                )
            crcs.append(crc)
        scene[spec.name] = crcs
    return {"windows": windows, "scene": scene}


def _crc_list(value: Any) -> bool:
    return isinstance(value, list) and all(
        isinstance(c, int) and not isinstance(c, bool) and 0 <= c < 2**32 for c in value
    )


def record_problem(record: Any, entry: SceneEntry) -> str | None:
    """What is malformed in a scene's ``chunk_crc32`` record, or None when it is well formed."""
    if not isinstance(record, Mapping) or set(record) != {"windows", "scene"}:
        return "must be an object with the keys 'windows' and 'scene'"
    windows, scene = record["windows"], record["scene"]
    if not isinstance(windows, Mapping) or set(windows) != set(CHECKSUMMED_WINDOW_ARRAYS):
        return f"'windows' must list the arrays {list(CHECKSUMMED_WINDOW_ARRAYS)}"
    for name, crcs in windows.items():
        if not _crc_list(crcs) or len(crcs) != entry.num_windows:
            return f"'windows/{name}' must hold {entry.num_windows} CRC32 values"
    if not isinstance(scene, Mapping) or set(scene) != {s.name for s in SCENE_ARRAYS}:
        return f"'scene' must list the arrays {[s.name for s in SCENE_ARRAYS]}"
    for name, crcs in scene.items():
        if not _crc_list(crcs):
            return f"'scene/{name}' must be a list of CRC32 values"
    return None


def chunk_problems(
    store: Path,
    entry: SceneEntry,
    record: Mapping[str, Any],
    *,
    read: bool,
    skip: Collection[str] = (),
) -> list[tuple[str, str]]:
    """Missing (and with ``read``, corrupt) chunks of a committed scene with a well-formed
    record, as (location, message) pairs; location ``windows/<array>[<window>]`` or
    ``scenes/<scene>/<array>[<keyframe>]``.

    Without ``read`` only the presence of each chunk file is checked (a stat per chunk).
    Arrays in ``skip`` (``windows/<array>`` or ``scenes/*/<array>``) are not checked.
    """
    problems: list[tuple[str, str]] = []

    def check(path: Path, recorded: int, where: str, what: str) -> None:
        if not path.is_file():
            problems.append((where, f"chunk {what} is missing"))
            return
        if read:
            found = file_crc32(path)
            if found != recorded:
                problems.append(
                    (
                        where,
                        f"chunk {what} is corrupt: CRC32 {found or 0:08x}, recorded "
                        f"{recorded:08x} when the scene committed",
                    )
                )

    for name, crcs in record["windows"].items():
        if f"{WINDOWS_GROUP}/{name}" in skip:
            continue
        ndim = len(next(s for s in WINDOW_ARRAYS if s.name == name).dims)
        for i, crc in enumerate(crcs):
            w = entry.window_start + i
            key = window_chunk_key(w, ndim)
            check(
                store / WINDOWS_GROUP / name / key,
                crc,
                f"{WINDOWS_GROUP}/{name}[{w}]",
                f"{key} (window {w} of scene {entry.name})",
            )
    group = store / SCENES_GROUP / entry.name
    for name, crcs in record["scene"].items():
        if f"{SCENES_GROUP}/*/{name}" in skip:
            continue
        where = f"{SCENES_GROUP}/{entry.name}/{name}"
        try:
            shape, chunks = _array_grid(group / name)
        except (OSError, ValueError, KeyError, TypeError):
            continue  # the metadata checks report the array's zarr.json
        indices = list(chunk_indices(shape, chunks))
        if len(indices) != len(crcs):
            problems.append(
                (where, f"has {len(indices)} chunks, the record of its commit {len(crcs)}")
            )
            continue
        per_keyframe = chunks[0] == 1 and len(indices) > 1
        for index, crc in zip(indices, crcs, strict=True):
            key = chunk_key(index)
            if per_keyframe:
                check(
                    group / name / key, crc, f"{where}[{index[0]}]", f"{key} (keyframe {index[0]})"
                )
            else:
                check(group / name / key, crc, where, key)
    return problems


def scene_integrity_problems(
    store: Path,
    entry: SceneEntry,
    group_attributes: Mapping[str, Any],
    *,
    read: bool,
    skip: Collection[str] = (),
) -> list[Problem]:
    """Every chunk problem of one committed scene, or a note when it has no record.

    Args:
        store: the store's folder.
        entry: the scene's entry in the root attributes.
        group_attributes: the attributes of its committed group.
        read: read every chunk and compare its CRC32 (else only check that each exists).
        skip: arrays not to check (see :func:`chunk_problems`).
    """
    where = f"{SCENES_GROUP}/{entry.name}"
    record = group_attributes.get(CHECKSUM_ATTRIBUTE)
    if record is None:
        return [
            Problem(
                location=where,
                message="no checksums recorded (written before chunk checksums existed): a "
                "missing chunk reads as its fill value and cannot be told from an empty one",
                severity=NOTE,
            )
        ]
    malformed = record_problem(record, entry)
    if malformed is not None:
        return [Problem(location=f"{where}/attributes/{CHECKSUM_ATTRIBUTE}", message=malformed)]
    found = chunk_problems(store, entry, record, read=read, skip=skip)
    problems = [Problem(location=loc, message=msg) for loc, msg in found]
    if problems:
        problems.append(
            Problem(
                location=where,
                message=f"{len(problems)} damaged chunk(s); to redo the scene, remove "
                f"{store / where} and rerun dogm preprocess with the same arguments",
            )
        )
    return problems
