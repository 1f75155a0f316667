"""Fast reads of one window's chunk: decode the chunk file directly when the array's zarr v3
metadata is the simple layout the store writes, else go through zarr.

The store writes every ``windows/`` array with a regular grid of one window per chunk, the
default chunk-key encoding (``c/<i>/0/...``), a little-endian ``bytes`` codec and one blosc or
zstd compressor. For exactly that metadata a chunk is ``decompress(file)`` viewed as the
array's dtype: this skips zarr's asyncio machinery, which costs ~1-2 ms per array read and
dominated the loader. Anything else (other codecs, a remote store) takes the zarr path.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numcodecs
import numpy as np
from numpy.typing import NDArray

_NUMERIC = {"float16", "float32", "float64", "int32", "int64", "uint8", "bool"}


class WindowChunkReader:
    """Reads ``array[index]`` of a zarr v3 array whose chunks hold one window each."""

    def __init__(self, array_dir: Path | str) -> None:
        self.array_dir = Path(array_dir)
        meta = json.loads((self.array_dir / "zarr.json").read_text())
        self.shape = tuple(meta["shape"])
        self.dtype = str(meta["data_type"])
        self.fill_value = meta.get("fill_value")
        self._decoder = self._direct_decoder(meta)
        self._zarr: Any = None

    def _direct_decoder(self, meta: dict[str, Any]) -> Any:
        if self.dtype not in _NUMERIC:
            return None
        chunks = meta.get("chunk_grid", {}).get("configuration", {}).get("chunk_shape")
        key = meta.get("chunk_key_encoding", {})
        if chunks != [1, *self.shape[1:]] or key.get("name") != "default":
            return None
        if key.get("configuration", {}).get("separator", "/") != "/":
            return None
        codecs = meta.get("codecs", [])
        if len(codecs) != 2 or codecs[0].get("name") != "bytes":
            return None
        if codecs[0].get("configuration", {}).get(
            "endian", "little"
        ) != "little" and self.dtype not in ("bool",):
            return None
        name, conf = codecs[1].get("name"), codecs[1].get("configuration", {})
        if name == "blosc":
            return numcodecs.Blosc(cname=conf.get("cname", "zstd"), clevel=conf.get("clevel", 5))
        if name == "zstd":
            return numcodecs.Zstd(level=conf.get("level", 0))
        return None

    @property
    def direct(self) -> bool:
        """True when chunks are decoded without zarr."""
        return self._decoder is not None

    def read(self, index: int, out: NDArray[Any] | None = None) -> NDArray[Any]:
        """(shape[1:]) array of window ``index``, decoded into ``out`` when given (its dtype
        and shape must be the array's; reusing one buffer saves an allocation per read)."""
        inner = self.shape[1:]
        dtype = np.dtype(self.dtype).newbyteorder("<") if self.dtype != "bool" else np.dtype(bool)
        if out is None:
            out = np.empty(inner, dtype=dtype)
        elif out.shape != inner or out.dtype != dtype or not out.flags.c_contiguous:
            raise ValueError(
                f"out must be a C-contiguous {inner} {dtype} array, got {out.shape} {out.dtype}"
            )
        if self._decoder is None:
            if self._zarr is None:
                import zarr

                self._zarr = zarr.open_array(str(self.array_dir), mode="r")
            out[...] = np.asarray(self._zarr[index])
            return out
        path = self.array_dir / "c" / str(index)
        for _ in inner:
            path = path / "0"
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            out[...] = self.fill_value
            return out
        self._decoder.decode(raw, out=out.view(np.uint8))
        return out
