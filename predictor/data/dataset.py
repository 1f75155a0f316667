"""A torch Dataset over the ``windows/`` group of a schema-v1 store.

Only complete windows are served (``window_complete``); the split and the input channels
can be selected. The zarr store is opened lazily in each process, so the dataset pickles
into DataLoader workers.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import zarr

from data_schemas import v1
from predictor.data.batch import INPUT_CHANNELS, WindowBatch
from predictor.data.chunks import WindowChunkReader
from predictor.errors import ConfigError

_READ = ("inputs", "vehicle", "flow", "flow_valid", "instance", "instance_dynamic")
_FIELDS = (*_READ, "index")


class WindowDataset(torch.utils.data.Dataset[dict[str, torch.Tensor]]):
    """Complete windows of a store as dicts of tensors (see :func:`collate_windows`).

    Args:
        store: path of the zarr store.
        splits: splits to serve (e.g. ``("train",)``); None = all.
        channels: input channel names to keep, in this order (default all of
            ``INPUT_CHANNELS``, e.g. drop ``velocity_u``/``velocity_v``).

    Each item: ``inputs (3, C, H, W) float32``, ``vehicle (5, H, W) float32``,
    ``flow (4, 2, H, W) float32`` cells, ``flow_valid (4, H, W) bool``,
    ``instance (5, H, W) int64``, ``instance_dynamic (K,) bool``, ``index () int64``.

    Raises:
        StoreError: no store, another schema version or malformed attributes.
        ConfigError: an unknown channel or split.
    """

    def __init__(
        self,
        store: Path | str,
        *,
        splits: Sequence[str] | None = None,
        channels: Sequence[str] | None = None,
    ) -> None:
        opened = v1.open_store(store)
        self.store = str(opened.path)
        #: the ground-truth settings of the store (state them with any result)
        self.ground_truth = opened.attributes.ground_truth
        names = tuple(channels) if channels is not None else INPUT_CHANNELS
        unknown = [c for c in names if c not in v1.INPUT_CHANNELS]
        if unknown or not names:
            raise ConfigError(f"channels {unknown or names} not among {list(v1.INPUT_CHANNELS)}")
        self.channels = names
        self._channel_index = [v1.INPUT_CHANNELS.index(c) for c in names]
        self._all_channels = list(self._channel_index) == list(range(len(v1.INPUT_CHANNELS)))
        windows = zarr.open_group(str(opened.path / v1.WINDOWS_GROUP), mode="r")
        complete = np.asarray(windows["window_complete"][:], dtype=bool)  # type: ignore[index]
        split = np.asarray(windows["split"][:], dtype=object)  # type: ignore[index]
        keep = complete.copy()
        if splits is not None:
            known = set(split.tolist())
            bad = [s for s in splits if s not in known]
            if bad:
                raise ConfigError(
                    f"splits {bad} not in store {self.store} (it has {sorted(known)})"
                )
            keep &= np.isin(split, list(splits))
        self.indices = np.flatnonzero(keep).astype(np.int64)
        self._scene_of, self._required = _window_scenes(opened, int(complete.size))
        self._arrays: dict[str, Any] | None = None
        self._decode_buffers: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return int(self.indices.size)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_arrays"] = None  # reopened in the worker
        state["_decode_buffers"] = None
        return state

    def _open(self) -> dict[str, Any]:
        if self._arrays is None:
            base = Path(self.store) / v1.WINDOWS_GROUP
            self._arrays = {n: WindowChunkReader(base / n, v1.window_array(n)) for n in _READ}
        return self._arrays

    def __getitem__(self, item: int) -> dict[str, torch.Tensor]:
        batch = self.__getitems__([item])
        return {f: getattr(batch, f)[0] for f in _FIELDS}

    def __getitems__(self, items: Sequence[int]) -> WindowBatch:
        """A whole batch at once (the DataLoader calls this when batching): every window is
        decoded into a reused float16 buffer and converted straight into the batch tensors,
        without the per-item tensors and the stack of the usual collate.

        (The batch is not allocated in shared memory here: that was measured slower than
        letting the DataLoader move it; see docs/predictor.md.)"""
        arrays = self._open()
        b, c = len(items), len(self.channels)
        h = w = v1.GRID_CELLS
        t_in, t_out, t_flow = v1.INPUT_FRAMES, v1.TARGET_FRAMES, v1.FUTURE_FRAMES

        def alloc(shape: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
            return torch.empty(shape, dtype=dtype)

        out = WindowBatch(
            inputs=alloc((b, t_in, c, h, w), torch.float32),
            vehicle=alloc((b, t_out, h, w), torch.float32),
            flow=alloc((b, t_flow, len(v1.VECTOR_AXES), h, w), torch.float32),
            flow_valid=alloc((b, t_flow, h, w), torch.bool),
            instance=alloc((b, t_out, h, w), torch.int64),
            instance_dynamic=alloc((b, v1.MAX_INSTANCES), torch.bool),
            index=torch.empty(b, dtype=torch.int64),
        )
        buffers = self._buffers()
        for j, item in enumerate(items):
            index = int(self.indices[item])
            out.index[j] = index
            inputs = self._read(arrays, buffers, "inputs", index)
            # float16 -> float32 inside copy_: ~5x faster than numpy's astype
            out.inputs[j].copy_(inputs if self._all_channels else inputs[:, self._channel_index])
            for name in ("vehicle", "flow", "flow_valid", "instance", "instance_dynamic"):
                getattr(out, name)[j].copy_(self._read(arrays, buffers, name, index))
        return out

    def _read(
        self, arrays: dict[str, Any], buffers: dict[str, np.ndarray], name: str, index: int
    ) -> torch.Tensor:
        """``windows/<name>[index]`` into its reused buffer; an unreadable chunk, or a missing
        one of a scene that recorded its chunks, raises StoreError naming it."""
        chunk = arrays[name].read(
            index,
            buffers[name],
            required=bool(self._required[index]),
            context=f"scene {self._scene_of.get(index, '?')}",
        )
        return torch.from_numpy(chunk)

    def _buffers(self) -> dict[str, np.ndarray]:
        if self._decode_buffers is None:
            arrays = self._open()
            self._decode_buffers = {
                n: np.empty(r.shape[1:], dtype=np.dtype(r.dtype)) for n, r in arrays.items()
            }
        return self._decode_buffers


def _window_scenes(store: v1.Store, num_windows: int) -> tuple[dict[int, str], np.ndarray]:
    """The scene of each window, and (N,) bool: the window's scene recorded its chunks when
    it committed, so each of them must exist (stores written before read absent chunks as
    their fill value)."""
    scene_of: dict[int, str] = {}
    required = np.zeros(num_windows, dtype=bool)
    for entry in store.attributes.scenes:
        scene_of.update((w, entry.name) for w in range(entry.window_start, entry.window_stop))
        if v1.CHECKSUM_ATTRIBUTE in store.scene_attributes(entry.name):
            required[entry.window_start : entry.window_stop] = True
    return scene_of, required


def collate_windows(samples: WindowBatch | Sequence[dict[str, torch.Tensor]]) -> WindowBatch:
    """A :class:`WindowBatch` from dataset items (or the batch that ``__getitems__`` made)."""
    if isinstance(samples, WindowBatch):
        return samples
    return WindowBatch(**{k: torch.stack([s[k] for s in samples]) for k in _FIELDS})
