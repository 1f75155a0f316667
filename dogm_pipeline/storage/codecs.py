"""Chunk compression of the store, and the measurement that chose it.

Measured with :func:`measure_codecs` on one window (all its arrays, 4.95 MB raw) of the real
scene-0916 (keyframes only, small filter preset, gt semantics), on the 2-core dev machine:

    codec                    bytes      ratio  encode ms  decode ms
    zstd-1                   1,165,760  4.25   15         13
    zstd-3                   1,145,971  4.32   32         16
    zstd-9                   1,117,375  4.43   89         13
    blosc-lz4-shuffle        1,472,351  3.36   15          7
    blosc-zstd3-shuffle      1,149,364  4.31   47          8
    blosc-zstd3-bitshuffle   1,290,366  3.84   51         14

``inputs`` (float16 probabilities and velocities) is 97 % of the bytes; the ground truth
compresses 100-400x whatever the codec. Decoding ``inputs`` alone with numcodecs (no zarr
overhead; what the loader pays per window): blosc-lz4 0.6-0.8 ms for 1.50 MB, blosc-zstd
2.6-3.5 ms for 1.17-1.21 MB, plain zstd-3 2.3 ms for 1.21 MB. The loader's goal (>= 200
windows/s on 2 cores) leaves ~10 ms of one core per window for everything, so ``inputs``
uses blosc-lz4 with byte shuffle (+28 % bytes, 3.5x faster decode) and every other array
blosc-zstd level 3 with byte shuffle (smallest within 0.3 %, decode ~1 ms).
"""

from __future__ import annotations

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

#: The codec of every array (see the module docstring for the measurement) ...
CHOSEN = "blosc-zstd3-shuffle"
#: ... except these, read on every training step.
CHOSEN_PER_ARRAY: dict[str, str] = {"inputs": "blosc-lz4-shuffle"}


def compressor(array_name: str = "") -> BytesBytesCodec:
    """The compressor of the chunks of ``array_name``."""
    return CANDIDATES[CHOSEN_PER_ARRAY.get(array_name, CHOSEN)]


def measure_codecs(arrays: Mapping[str, NDArray[Any]], repeats: int = 3) -> list[dict[str, Any]]:
    """Compressed bytes and encode/decode time of each candidate on the given chunks.

    Args:
        arrays: name -> one chunk (e.g. the arrays of one window).

    Returns:
        One row per candidate: codec, bytes, raw_bytes, ratio, encode_ms, decode_ms.
    """
    import asyncio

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
            assert out is not None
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
