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
from predictor.errors import StoreError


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

    def _error(self, index: int, problem: str, context: str) -> StoreError:
        key = v1.window_chunk_key(index, len(self.shape))
        where = f"window {index}" + (f" of {context}" if context else "")
        store = self.array_dir.parent.parent
        return StoreError(
            f"chunk {v1.WINDOWS_GROUP}/{self.array_dir.name}/{key} ({where}) {problem}; run "
            f"dogm validate --deep {store}"
        )

    def read(
        self,
        index: int,
        out: NDArray[Any] | None = None,
        *,
        required: bool = False,
        context: str = "",
    ) -> NDArray[Any]:
        """(shape[1:]) array of window ``index``, decoded into ``out`` when given (its dtype
        and shape must be the array's; reusing one buffer saves an allocation per read).

        Args:
            index: the window.
            out: the buffer to decode into.
            required: the chunk must exist (its scene recorded it when it committed); else a
                missing chunk reads as the fill value (stores written before every chunk was).
            context: what to name with the window in an error, e.g. ``scene scene-0061``.

        Raises:
            StoreError: the chunk is unreadable, or missing while ``required``, naming the
                array, the window and its chunk.
        """
        inner = self.shape[1:]
        dtype = np.dtype(self.dtype).newbyteorder("<") if self.dtype != "bool" else np.dtype(bool)
        if out is None:
            out = np.empty(inner, dtype=dtype)
        elif out.shape != inner or out.dtype != dtype or not out.flags.c_contiguous:
            raise ValueError(
                f"out must be a C-contiguous {inner} {dtype} array, got {out.shape} {out.dtype}"
            )
        path = self.array_dir / v1.window_chunk_key(index, len(self.shape))
        if required and not path.is_file():
            raise self._error(index, "is missing", context)
        try:
            if self._decoder is None:
                if self._zarr is None:
                    import zarr

                    self._zarr = zarr.open_array(str(self.array_dir), mode="r")
                out[...] = np.asarray(self._zarr[index])
                return out
            try:
                raw = path.read_bytes()
            except FileNotFoundError:
                out[...] = self.fill_value
                return out
            decoded = self._decoder.decode(raw, out=out.view(np.uint8))
        except StoreError:
            raise
        except Exception as exc:  # numcodecs and zarr raise several types on bad bytes
            reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise self._error(index, f"is unreadable ({reason})", context) from exc
        if np.asarray(decoded).nbytes != out.nbytes:
            raise self._error(index, "decodes to the wrong size", context)
        return out
