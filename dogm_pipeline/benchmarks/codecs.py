"""Compressed size and encode/decode time of candidate chunk compressors on given chunks.

The measurement behind the compressors that :mod:`data_schemas.v1.codecs` declares; its
figures are in docs/storage.md.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray
from zarr.abc.codec import BytesBytesCodec
from zarr.codecs import BloscCodec, ZstdCodec

#: Candidates of the measurement: name -> compressor.
CANDIDATES: dict[str, BytesBytesCodec] = {
    "zstd-1": ZstdCodec(level=1),
    "zstd-3": ZstdCodec(level=3),
    "zstd-9": ZstdCodec(level=9),
    "blosc-lz4-shuffle": BloscCodec(cname="lz4", clevel=5, shuffle="shuffle"),
    "blosc-zstd3-shuffle": BloscCodec(cname="zstd", clevel=3, shuffle="shuffle"),
    "blosc-zstd3-bitshuffle": BloscCodec(cname="zstd", clevel=3, shuffle="bitshuffle"),
}


def measure_codecs(arrays: Mapping[str, NDArray[Any]], repeats: int = 3) -> list[dict[str, Any]]:
    """Compressed bytes and encode/decode time of each candidate on the given chunks.

    Args:
        arrays: name -> one chunk (e.g. the arrays of one window).
        repeats: encodes and decodes per chunk; the mean is reported.

    Returns:
        One row per candidate: codec, bytes, raw_bytes, ratio, encode_ms, decode_ms.
    """
    from zarr.core.array_spec import ArrayConfig, ArraySpec
    from zarr.core.buffer import default_buffer_prototype
    from zarr.core.dtype import parse_data_type

    proto = default_buffer_prototype()
    rows = []
    for name, codec in CANDIDATES.items():
        total, raw, enc_s, dec_s = 0, 0, 0.0, 0.0
        for arr in arrays.values():
            a = np.ascontiguousarray(arr)
            spec = ArraySpec(
                shape=a.shape,
                dtype=parse_data_type(a.dtype, zarr_format=3),
                fill_value=0,
                config=ArrayConfig(order="C", write_empty_chunks=True),
                prototype=proto,
            )
            c = codec.evolve_from_array_spec(spec)
            buf = proto.buffer.from_bytes(a.tobytes())
            t0 = time.perf_counter()
            for _ in range(repeats):
                out = list(asyncio.run(c.encode([(buf, spec)])))[0]
            t1 = time.perf_counter()
            for _ in range(repeats):
                asyncio.run(c.decode([(out, spec)]))
            t2 = time.perf_counter()
            if out is None:
                raise RuntimeError(f"codec {name} produced no output")
            total += len(out)
            raw += a.nbytes
            enc_s += (t1 - t0) / repeats
            dec_s += (t2 - t1) / repeats
        rows.append(
            {
                "codec": name,
                "bytes": total,
                "raw_bytes": raw,
                "ratio": raw / max(total, 1),
                "encode_ms": 1e3 * enc_s,
                "decode_ms": 1e3 * dec_s,
            }
        )
    return rows
