"""How the chunks of a schema-v1 store are encoded: declared here, so that writers and readers
agree without either guessing the other's choice.

Every array is a zarr v3 array with a regular chunk grid, the default chunk-key encoding
(``c/<i>/<j>/...``, separator ``/``), one serializer (``bytes``, little-endian, for numbers and
booleans; ``vlen-utf8`` for strings) and one compressor, :class:`CodecSpec`. Why these
compressors: docs/storage.md (the measurement that chose them).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Separator of the default chunk-key encoding of every array.
CHUNK_KEY_SEPARATOR = "/"


@dataclass(frozen=True, kw_only=True)
class CodecSpec:
    """A zarr v3 bytes-to-bytes compressor as its metadata names it.

    Attributes:
        name: ``blosc`` or ``zstd`` (the zarr v3 codec names).
        configuration: its configuration without ``typesize``, which blosc takes from the
            array's dtype (item size in bytes).
    """

    name: str
    configuration: tuple[tuple[str, Any], ...]

    def __post_init__(self) -> None:
        if self.name not in ("blosc", "zstd"):
            raise ValueError(f"codec {self.name!r}: schema v1 declares blosc or zstd only")

    @property
    def config(self) -> dict[str, Any]:
        """The configuration as a dict."""
        return dict(self.configuration)

    def metadata(self, dtype: str) -> dict[str, Any]:
        """The codec entry that zarr v3 writes into ``zarr.json`` for an array of ``dtype``."""
        conf = self.config
        if self.name == "blosc":
            conf = {"typesize": itemsize(dtype), **conf}
        return {"name": self.name, "configuration": conf}


#: Bytes per blosc block of the zstd compressors: blosc's automatic choice for zstd at level
#: 1 splits an 800 x 800 float16 grid into small blocks; whole-MiB blocks encode the scene
#: grids 1.6x faster and decode them 1.7x faster, 2-8 % smaller, and halve the decode of the
#: windows' ground truth (docs/storage.md). Chunks smaller than a block are one block.
ZSTD_BLOCKSIZE = 1 << 20

#: The compressor of ``inputs``, read on every training step: fast to decode.
BLOSC_LZ4 = CodecSpec(
    name="blosc",
    configuration=(("cname", "lz4"), ("clevel", 5), ("shuffle", "shuffle"), ("blocksize", 0)),
)
#: The compressor of every other array: small.
BLOSC_ZSTD3 = CodecSpec(
    name="blosc",
    configuration=(
        ("cname", "zstd"), ("clevel", 3), ("shuffle", "shuffle"), ("blocksize", ZSTD_BLOCKSIZE),
    ),
)  # fmt: skip
#: The compressor of the four filter-resolution grids of a scene (states, velocity,
#: velocity_cov, velocity_valid; 800 x 800 per keyframe, most of what preprocessing writes):
#: level 1 instead of 3 made scene-0916's scene groups 0.12 % larger and cut the CPU of
#: preprocessing's write stage by about 30 % (docs/storage.md).
BLOSC_ZSTD1 = CodecSpec(
    name="blosc",
    configuration=(
        ("cname", "zstd"), ("clevel", 1), ("shuffle", "shuffle"), ("blocksize", ZSTD_BLOCKSIZE),
    ),
)  # fmt: skip

#: Compressor settings that are the writer's choice: a chunk's blosc header says how to
#: decode it whatever the level and the block size, so validation accepts any level blosc
#: knows (1-9) and any block size (0: blosc's automatic one), and the values declared above
#: are what this writer uses. (Stores written before 2026-12-18 have level 3 on the scene
#: grids, and before 2026-12-18's fifth session automatic blocks everywhere; they validate
#: and read the same.)
WRITER_CHOICES = {"clevel": range(1, 10), "blocksize": range(0, 2**31)}


def itemsize(dtype: str) -> int:
    """Bytes per element of a schema dtype (1 for ``string``, as zarr's vlen codec reports)."""
    return 1 if dtype == "string" else int(np.dtype(dtype).itemsize)


def serializer_name(dtype: str) -> str:
    """The array-to-bytes codec of a schema dtype."""
    return "vlen-utf8" if dtype == "string" else "bytes"


def codec_problems(
    codecs: Sequence[Mapping[str, Any]], dtype: str, compressor: CodecSpec
) -> list[str]:
    """What differs between an array's ``codecs`` metadata and the declared pipeline.

    Returns:
        One message per difference; empty when the chunks decode as the schema says.
    """
    codecs = list(codecs)
    if len(codecs) != 2:
        return [
            f"codecs {[c.get('name') for c in codecs]}, expected "
            f"[{serializer_name(dtype)!r}, {compressor.name!r}]"
        ]
    problems: list[str] = []
    serializer, found = codecs
    if serializer.get("name") != serializer_name(dtype):
        problems.append(
            f"serializer {serializer.get('name')!r}, expected {serializer_name(dtype)!r}"
        )
    elif serializer.get("name") == "bytes" and itemsize(dtype) > 1:
        endian = (serializer.get("configuration") or {}).get("endian")
        if endian != "little":
            problems.append(f"bytes codec endian {endian!r}, expected 'little'")
    want = compressor.metadata(dtype)
    if found.get("name") != want["name"]:
        problems.append(f"compressor {found.get('name')!r}, expected {want['name']!r}")
    else:
        conf = found.get("configuration") or {}
        for key, value in want["configuration"].items():
            got = conf.get(key)
            if key in WRITER_CHOICES:
                allowed = WRITER_CHOICES[key]
                if type(got) is not int or got not in allowed:
                    problems.append(
                        f"compressor {want['name']} {key} = {got!r}, expected an integer "
                        f"{allowed.start}..{allowed.stop - 1}"
                    )
            elif got != value:
                problems.append(f"compressor {want['name']} {key} = {got!r}, expected {value!r}")
    return problems


def chunk_key(chunk_index: Sequence[int]) -> str:
    """Path of a chunk relative to its array's folder, e.g. ``c/12/0/0`` (default encoding)."""
    return CHUNK_KEY_SEPARATOR.join(["c", *(str(int(i)) for i in chunk_index)])
