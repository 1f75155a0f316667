"""Fast reads of one window's chunk, decoded as :mod:`data_schemas.v1` declares it.

Every ``windows/`` array holds one window per chunk. When an array's ``zarr.json`` shows the
codecs, chunk grid and chunk-key encoding that the schema declares for it, a chunk is
``decompress(file)`` viewed as the array's dtype: this skips zarr's asyncio machinery, which
costs about a millisecond per array read and dominated the loader. Anything else (another
layout, string arrays) is read through zarr.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numcodecs
import numpy as np
from numpy.typing import NDArray

from data_schemas import v1


def _decoder(codec: v1.CodecSpec) -> Any:
    """The numcodecs decoder of a declared compressor (decompression reads its own header)."""
    conf = codec.config
    if codec.name == "blosc":
        return numcodecs.Blosc(cname=conf["cname"], clevel=conf["clevel"])
    return numcodecs.Zstd(level=conf.get("level", 0))


class WindowChunkReader:
    """Reads ``windows/<name>[index]`` of a store.

    Args:
        array_dir: folder of the array (``<store>/windows/<name>``).
        spec: the schema's declaration of the array (default: looked up by folder name).
    """

    def __init__(self, array_dir: Path | str, spec: v1.ArraySpec | None = None) -> None:
        self.array_dir = Path(array_dir)
        self.spec = spec if spec is not None else v1.window_array(self.array_dir.name)
        meta = json.loads((self.array_dir / "zarr.json").read_text())
        self.shape = tuple(meta["shape"])
        self.dtype = str(meta["data_type"])
        self.fill_value = meta.get("fill_value")
        self._decoder = _decoder(self.spec.compressor) if self._declared(meta) else None
        self._zarr: Any = None

    def _declared(self, meta: dict[str, Any]) -> bool:
        """The array is laid out exactly as the schema declares, with a numeric dtype."""
        if self.spec.dtype == "string" or self.dtype != self.spec.dtype:
            return False
        chunks = meta.get("chunk_grid", {}).get("configuration", {}).get("chunk_shape")
        key = meta.get("chunk_key_encoding", {})
        separator = key.get("configuration", {}).get("separator", "/")
        if chunks != [1, *self.shape[1:]] or key.get("name") != "default":
            return False
        if separator != v1.CHUNK_KEY_SEPARATOR:
            return False
        return not v1.codec_problems(meta.get("codecs", []), self.dtype, self.spec.compressor)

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
        path = self.array_dir / v1.chunk_key((index, *(0 for _ in inner)))
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            out[...] = self.fill_value
            return out
        self._decoder.decode(raw, out=out.view(np.uint8))
        return out
