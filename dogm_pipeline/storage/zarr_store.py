"""The zarr v3 store of schema v1: creation, per-scene atomic commits, resume checks.

Layout and every array are declared in :mod:`data_schemas.v1`; this module is the only
importer of zarr in the pipeline.

Commit protocol of a scene (each scene writes only its own chunks, so scenes may run in
parallel processes):
    1. clear ``window_complete`` of its windows and remove any earlier copy of the scene;
    2. write its window chunks;
    3. write ``scenes/<name>.partial/`` (arrays and attributes, ``complete`` = true; the
       pipeline stages it keyframe by keyframe while the scene is filtered, :class:`SceneWriter`);
    4. rename ``scenes/<name>.partial`` to ``scenes/<name>`` (atomic on a local filesystem);
    5. set ``window_complete`` of its windows.
A scene is finished when its group exists and all its windows are complete; anything else is
redone on resume. Readers use only windows with ``window_complete``.

Every chunk of a scene is written, also one that holds only the fill value (zarr would skip
it), and the commit records the CRC32 of each chunk file in the scene group
(:mod:`data_schemas.v1.integrity`): a missing or damaged chunk is then an error a reader can
tell, never a silent fill value.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from numpy.typing import NDArray

from data_schemas import v1
from dogm_pipeline.errors import StoreError
from dogm_pipeline.geometry import FlatPose, GridSpec
from dogm_pipeline.storage.codecs import compressor
from dogm_pipeline.storage.records import SceneArrays, WindowArrays

#: Suffix of a store being created (renamed to its name when complete).
CREATING_SUFFIX = ".creating"

_WINDOW_SHAPES: dict[str, tuple[int, ...]] = {
    d.name: (d.size,) for d in v1.WINDOW_DIMENSIONS if d.size is not None
}
#: zarr's runtime config of the arrays a scene writes: all-fill chunks are written too, so
#: that an absent chunk of a committed scene means a lost one
_WRITE_EVERY_CHUNK = {"array.write_empty_chunks": True}


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value))


def create_array(group: zarr.Group, spec: v1.ArraySpec, shape: tuple[int, ...]) -> zarr.Array:
    """Create (or replace) the array of ``spec`` in ``group`` as the schema declares it."""
    dtype: Any = str if spec.dtype == "string" else spec.dtype
    with zarr.config.set(_WRITE_EVERY_CHUNK):
        return group.create_array(
            spec.name,
            shape=shape,
            chunks=spec.chunk_shape(shape),
            dtype=dtype,
            compressors=[compressor(spec)],
            fill_value=spec.fill_value,
            dimension_names=spec.dims,
            attributes=v1.array_attributes(spec),
            chunk_key_encoding={"name": "default", "separator": v1.CHUNK_KEY_SEPARATOR},
            overwrite=True,
        )


def writable_array(group: zarr.Group, name: str) -> zarr.Array:
    """The array ``name`` of ``group``, opened to write every chunk (all-fill ones too)."""
    with zarr.config.set(_WRITE_EVERY_CHUNK):
        arr = group[name]
    if not isinstance(arr, zarr.Array):
        raise StoreError(f"{group.store_path}/{name} is a group, expected an array")
    return arr


def as_stored(spec: v1.ArraySpec, value: Any) -> NDArray[Any]:
    """``value`` in the dtype the schema declares for ``spec`` (strings as an object array);
    no copy when it has that dtype already."""
    if spec.dtype == "string":
        return np.asarray(value, dtype=object)
    a = np.asarray(value)
    if a.dtype == np.dtype(spec.dtype):
        return a
    out = np.empty(a.shape, spec.dtype)
    _cast_into(a, out)
    return out


def _cast_into(a: NDArray[Any], out: NDArray[Any]) -> None:
    """``out[...] = a`` (the same shape). float32 -> float16 goes through torch's cast
    (vectorised; numpy 1.x converts element by element in software, an order of magnitude
    slower): both round to nearest even, so the bits are numpy's
    (tests/storage/test_stored_cast.py)."""
    if out.dtype == np.float16 and a.dtype == np.float32 and a.size:
        import torch  # a dependency of the package; imported once per process

        torch.from_numpy(out).copy_(torch.from_numpy(np.ascontiguousarray(a)))
    else:
        out[...] = a


#: Bytes of stored keyframes that :func:`write_scene_array` hands to zarr at a time: a few
#: chunks, which zarr compresses in parallel, in a buffer small enough to be reused
_KEYFRAME_BATCH_BYTES = 16 * 2**20


class _KeyframeStream:
    """One scene array written keyframe by keyframe, in order: each keyframe is cast into a
    buffer of a few keyframes (about :data:`_KEYFRAME_BATCH_BYTES`, at least two), which goes
    to zarr when full or when the last keyframe is in (zarr compresses those chunks in
    parallel). The (K, ...) array is never made."""

    def __init__(
        self, group: zarr.Group, spec: v1.ArraySpec, keyframes: int, first: NDArray[Any]
    ) -> None:
        self.spec = spec
        self.keyframes = keyframes
        self.shape = tuple(np.shape(first))
        self._arr = create_array(group, spec, (keyframes, *self.shape))
        frame_bytes = max(1, int(np.prod(self.shape)) * np.dtype(spec.dtype).itemsize)
        per_batch = min(keyframes, max(2, _KEYFRAME_BATCH_BYTES // frame_bytes))
        self._buf = np.empty((per_batch, *self.shape), spec.dtype)
        self._written = 0
        self._pending = 0

    @property
    def added(self) -> int:
        """Keyframes added so far."""
        return self._written + self._pending

    def add(self, frame: NDArray[Any]) -> None:
        """Add the next keyframe (written once its batch is full or it is the last)."""
        k = self.added
        if k >= self.keyframes:
            raise ValueError(f"scene array {self.spec.name}: more than {self.keyframes} keyframes")
        if np.shape(frame) != self.shape:
            raise ValueError(
                f"scene array {self.spec.name}: keyframe {k} has shape {np.shape(frame)}, "
                f"keyframe 0 {self.shape}"
            )
        _cast_into(np.asarray(frame), self._buf[self._pending])
        self._pending += 1
        if self._pending == len(self._buf) or self.added == self.keyframes:
            start = self._written
            self._arr[start : start + self._pending] = self._buf[: self._pending]
            self._written += self._pending
            self._pending = 0


def write_scene_array(
    group: zarr.Group, spec: v1.ArraySpec, value: NDArray[Any] | Sequence[NDArray[Any]]
) -> None:
    """Create the scene array of ``spec`` in ``group`` and write ``value``: a numpy array, or
    the list of its keyframes' arrays, cast into the stored dtype a few keyframes (chunks) at
    a time, so that the (K, ...) array is never made (see :class:`SceneArrays`)."""
    if isinstance(value, np.ndarray) or spec.dtype == "string":
        data = as_stored(spec, value)
        arr = create_array(group, spec, tuple(data.shape))
        if data.size:
            arr[...] = data
        return
    if not len(value):
        raise ValueError(f"scene array {spec.name}: a list of keyframes needs at least one")
    stream = _KeyframeStream(group, spec, len(value), value[0])
    for frame in value:
        stream.add(frame)


def _object(values: Sequence[str]) -> NDArray[np.object_]:
    out = np.empty(len(values), dtype=object)
    out[:] = list(values)
    return out


def create_store(
    path: Path,
    plans: Sequence[v1.SceneEntry],
    attributes: Mapping[str, Any],
) -> None:
    """Create an empty store for these scenes (overwrites whatever is at ``path``).

    ``attributes`` holds the root attributes except ``schema_version``, ``counts`` and
    ``scenes``, which follow from the plan.

    Raises:
        StoreError: the store cannot be written there (read-only, no space, a file in the
            way), naming the path and the reason.
    """
    try:
        _create_store(path, plans, attributes)
    except OSError as exc:
        raise StoreError(
            f"cannot create the store {path}: {os_error_text(exc)}; check that "
            f"{path.parent} is a writable folder with free space, or choose another --out"
        ) from None


def os_error_text(exc: OSError) -> str:
    """``strerror (file)`` of an OS error, e.g. ``No space left on device (/s/x/c/0)``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    return f"{reason} ({exc.filename})" if exc.filename else reason


def _create_store(
    path: Path, plans: Sequence[v1.SceneEntry], attributes: Mapping[str, Any]
) -> None:
    # built beside its place and renamed in: a run killed while creating leaves no store
    # that looks usable, only ``<name>.creating``, which the next creation removes
    final = path
    path = final.with_name(final.name + CREATING_SUFFIX)
    if path.exists():
        shutil.rmtree(path)
    n = plans[-1].window_stop if plans else 0
    per_split: dict[str, int] = {}
    for p in plans:
        per_split[p.split] = per_split.get(p.split, 0) + p.num_windows
    root = zarr.open_group(str(path), mode="w", zarr_format=3)
    attrs = dict(_jsonable(dict(attributes)))
    attrs.update(
        schema_version=v1.SCHEMA_VERSION,
        counts={"scenes": len(plans), "windows": n, "windows_per_split": per_split},
        scenes=[p.to_json() for p in plans],
    )
    v1.parse_root_attributes(attrs, where=f"the new store {final}")  # never write a malformed one
    root.attrs.update(attrs)
    root.create_group(v1.SCENES_GROUP)
    windows = root.create_group(
        v1.WINDOWS_GROUP, attributes={"description": "training windows, one per chunk"}
    )
    arrays = {}
    for spec in v1.WINDOW_ARRAYS:
        shape = (n,) + tuple(_WINDOW_SHAPES[d][0] for d in spec.dims[1:])
        arrays[spec.name] = create_array(windows, spec, shape)
    if n:
        arrays["scene_name"][:] = _object([p.name for p in plans for _ in range(p.num_windows)])
        arrays["split"][:] = _object([p.split for p in plans for _ in range(p.num_windows)])
        arrays["present_keyframe"][:] = np.array(
            [v1.present_keyframe(i) for p in plans for i in range(p.num_windows)], dtype=np.int32
        )
    if final.exists():
        shutil.rmtree(final)
    os.replace(path, final)


def read_root_attributes(path: Path) -> v1.RootAttributes:
    """Typed root attributes of an existing store (its schema version checked).

    Raises:
        StoreError: no store at ``path``, another schema version or malformed attributes.
    """
    return v1.open_store(path).attributes


def check_compatible(
    path: Path, attributes: Mapping[str, Any], plans: Sequence[v1.SceneEntry]
) -> None:
    """Refuse to resume a store made with another schema version, config, source or scenes.

    Raises:
        StoreError: naming the store and what differs; the fix is --overwrite or another --out.
    """
    hint = "pass --overwrite to replace it, or choose another --out"
    try:
        found = read_root_attributes(path)
    except StoreError as exc:
        raise StoreError(f"{exc}; {hint}") from None
    want = _jsonable(dict(attributes))
    if found.config != want.get("config"):
        diff = _dict_diff(found.config, want.get("config") or {})
        raise StoreError(f"store {path} was made with another config (differs in {diff}); {hint}")
    source = {"dataroot": found.source.dataroot, "version": found.source.version}
    if source != want.get("source"):
        raise StoreError(
            f"store {path} was made from source {source}, not {want.get('source')}; {hint}"
        )
    if list(found.scenes) != list(plans):
        raise StoreError(f"store {path} was made for other scenes or windows; {hint}")


def _dict_diff(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            out += _dict_diff(va, vb, f"{prefix}{key}.")
        elif va != vb:
            out.append(f"{prefix}{key}")
    return out


def _scene_dir(path: Path, name: str) -> Path:
    return path / v1.SCENES_GROUP / name


def _partial_dir(path: Path, name: str) -> Path:
    return path / v1.SCENES_GROUP / f"{name}{v1.PARTIAL_SUFFIX}"


def window_flags(path: Path) -> NDArray[np.bool_]:
    """(N,) bool ``window_complete`` of the store."""
    arr = zarr.open_array(str(path / v1.WINDOWS_GROUP / "window_complete"), mode="r")
    return np.asarray(arr[:], dtype=bool)


def scene_is_committed(path: Path, plan: v1.SceneEntry) -> bool:
    """The scene's group is in place and marked complete (its windows may still be pending)."""
    meta = _scene_dir(path, plan.name) / "zarr.json"
    if not meta.is_file():
        return False
    try:
        attrs = json.loads(meta.read_text()).get("attributes") or {}
    except (OSError, json.JSONDecodeError):
        return False
    return attrs.get("complete") is True


def scene_is_finished(
    path: Path, plan: v1.SceneEntry, flags: NDArray[np.bool_] | None = None
) -> bool:
    """Committed and every window of it complete: a resume skips it."""
    if not scene_is_committed(path, plan):
        return False
    if plan.num_windows == 0:
        return True
    try:
        if flags is None:  # this scene's flags only (a scene task asks; one chunk a window)
            arr = zarr.open_array(str(path / v1.WINDOWS_GROUP / "window_complete"), mode="r")
            own = np.asarray(arr[plan.window_start : plan.window_stop], dtype=bool)
        else:
            own = flags[plan.window_start : plan.window_stop]
    except Exception:  # a chunk torn by a kill reads as not finished
        return False
    return bool(own.all())


def remove_stale_partials(path: Path) -> list[str]:
    """Delete ``*.partial`` scene groups left by an interrupted run; returns their names."""
    scenes = path / v1.SCENES_GROUP
    removed = []
    for d in sorted(scenes.glob(f"*{v1.PARTIAL_SUFFIX}")) if scenes.is_dir() else []:
        # zarr writes every file through a ``<name>.<uuid>.partial`` temporary, which a kill
        # can leave behind: those are files, staged scenes are folders
        if d.is_dir():
            shutil.rmtree(d)
        else:
            d.unlink(missing_ok=True)
        removed.append(d.name)
    return removed


def begin_scene(path: Path, plan: v1.SceneEntry) -> None:
    """Step 1: mark the scene's windows incomplete and drop any earlier copy of it."""
    if plan.num_windows:
        flags = zarr.open_array(str(path / v1.WINDOWS_GROUP / "window_complete"), mode="r+")
        flags[plan.window_start : plan.window_stop] = False
    for d in (_partial_dir(path, plan.name), _scene_dir(path, plan.name)):
        if d.exists():
            shutil.rmtree(d)


def open_windows(path: Path, mode: str = "r+") -> zarr.Group:
    """The ``windows`` group."""
    return zarr.open_group(str(path / v1.WINDOWS_GROUP), mode=mode)  # type: ignore[arg-type]


class WindowWriter:
    """Step 2 for window after window: the ``windows`` arrays, each opened once (opening an
    array reads its metadata) and written one whole chunk (one window) at a time."""

    def __init__(self, group: zarr.Group) -> None:
        self._group = group
        self._arrays: dict[str, zarr.Array] = {}

    def write(self, index: int, window: WindowArrays, fields: Sequence[str] | None = None) -> None:
        """Write window ``index`` (every array, or only ``fields``)."""
        values = window.fields()
        for name in fields if fields is not None else values:
            arr = self._arrays.get(name)
            if arr is None:
                arr = self._arrays[name] = writable_array(self._group, name)
            arr[index : index + 1] = as_stored(v1.window_array(name), values[name])[None]


def write_window(
    group: zarr.Group, index: int, window: WindowArrays, fields: Sequence[str] | None = None
) -> None:
    """Step 2: write window ``index`` (every array, or only ``fields``); a scene's windows
    go through one :class:`WindowWriter`."""
    WindowWriter(group).write(index, window, fields)


class SceneWriter:
    """Steps 3-5 of a scene, its keyframes written as they are made: the scene group is
    staged in ``scenes/<name>.partial/`` from the start, :meth:`commit` renames it into place
    (a failed or killed scene leaves only the staged folder, which :meth:`abort`, the next
    :func:`begin_scene` or :func:`remove_stale_partials` removes).

    The arrays with a keyframe axis go in keyframe by keyframe (:meth:`add_keyframe`), so a
    scene holds a few keyframes' grids at a time, not all of them; the others whole
    (:meth:`write`)."""

    def __init__(self, path: Path, plan: v1.SceneEntry) -> None:
        self._path = path
        self._plan = plan
        self._staging = _partial_dir(path, plan.name)
        if self._staging.exists():
            shutil.rmtree(self._staging)
        self._group = zarr.open_group(str(self._staging), mode="w", zarr_format=3)
        self._streams: dict[str, _KeyframeStream] = {}
        self._whole: set[str] = set()

    def add_keyframe(self, values: Mapping[str, NDArray[Any]]) -> None:
        """The next keyframe's arrays of the keyframe-axis scene arrays, by name."""
        for name, frame in values.items():
            stream = self._streams.get(name)
            if stream is None:
                spec = v1.scene_array(name)
                stream = self._streams[name] = _KeyframeStream(
                    self._group, spec, self._plan.keyframes, frame
                )
            stream.add(frame)

    def write(self, name: str, value: NDArray[Any] | Sequence[NDArray[Any]]) -> None:
        """A whole scene array (or the list of its keyframes' arrays)."""
        write_scene_array(self._group, v1.scene_array(name), value)
        self._whole.add(name)

    def commit(self, attributes: Mapping[str, Any]) -> None:
        """Record the chunks' CRC32, rename the group into place, mark its windows complete.

        Raises:
            StoreError: an array was not written, or not for every planned keyframe.
        """
        for spec in v1.SCENE_ARRAYS:
            stream = self._streams.get(spec.name)
            if stream is None and spec.name not in self._whole:
                raise StoreError(f"scene {self._plan.name}: array {spec.name} was not written")
            if stream is not None and stream.added != self._plan.keyframes:
                raise StoreError(
                    f"scene {self._plan.name}: {stream.added} keyframes of {spec.name} "
                    f"written, the store planned {self._plan.keyframes}"
                )
        path, plan = self._path, self._plan
        try:
            checksums = v1.scene_record(path, plan, self._staging)
        except FileNotFoundError as exc:
            raise StoreError(f"{exc}; the store {path} is damaged, write it again") from None
        self._group.attrs.update(
            _jsonable(
                {
                    **attributes,
                    "complete": True,
                    "window_start": plan.window_start,
                    "window_stop": plan.window_stop,
                    v1.CHECKSUM_ATTRIBUTE: checksums,
                }
            )
        )
        os.replace(self._staging, _scene_dir(path, plan.name))
        if plan.num_windows:
            flags = zarr.open_array(str(path / v1.WINDOWS_GROUP / "window_complete"), mode="r+")
            flags[plan.window_start : plan.window_stop] = True

    def abort(self) -> None:
        """Remove the staged group (the scene failed; nothing of it is committed)."""
        shutil.rmtree(self._staging, ignore_errors=True)


def commit_scene(path: Path, plan: v1.SceneEntry, scene: SceneArrays) -> None:
    """Steps 3-5 for a scene whose arrays are all made: stage, rename, mark complete."""
    writer = SceneWriter(path, plan)
    for name, value in scene.fields().items():
        writer.write(name, value)
    writer.commit(scene.attributes)


def update_root_attributes(path: Path, values: Mapping[str, Any]) -> None:
    """Merge ``values`` into the root attributes (main process only)."""
    root = zarr.open_group(str(path), mode="r+")
    root.attrs.update(_jsonable(dict(values)))


def read_scene_keyframe_tokens(path: Path, name: str) -> list[str]:
    """Sample tokens stored for a committed scene."""
    arr = zarr.open_array(str(_scene_dir(path, name) / "sample_token"), mode="r")
    return [str(t) for t in np.asarray(arr[:], dtype=object)]


def read_window_arrays(path: Path, index: int, names: Sequence[str]) -> dict[str, NDArray[Any]]:
    """Arrays of window ``index`` (leading axis removed)."""
    group = open_windows(path, mode="r")
    out = {}
    for n in names:
        arr = group[n]
        assert isinstance(arr, zarr.Array)
        out[n] = np.asarray(arr[index])
    return out


def read_scene_grids(path: Path, name: str) -> list[tuple[GridSpec, FlatPose]]:
    """The filter grid and its world pose at every keyframe of a committed scene."""
    group = zarr.open_group(str(_scene_dir(path, name)), mode="r")
    grid = GridSpec(
        size_cells=int(group.attrs["grid_size_cells"]),  # type: ignore[arg-type]
        resolution_m=float(group.attrs["grid_resolution_m"]),  # type: ignore[arg-type]
    )
    poses = np.asarray(group["grid_pose"][...], dtype=np.float64)  # type: ignore[index]
    return [(grid, FlatPose(x_m=float(p[0]), y_m=float(p[1]), yaw_rad=float(p[2]))) for p in poses]
