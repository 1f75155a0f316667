"""zarr codec objects for the compressors that :mod:`data_schemas.v1` declares per array."""

from __future__ import annotations

from zarr.abc.codec import BytesBytesCodec
from zarr.codecs import BloscCodec, ZstdCodec

from data_schemas import v1


def zarr_compressor(codec: v1.CodecSpec) -> BytesBytesCodec:
    """The zarr v3 codec object of a declared compressor."""
    if codec.name == "blosc":
        return BloscCodec(**codec.config)
    return ZstdCodec(**codec.config)


def compressor(spec: v1.ArraySpec) -> BytesBytesCodec:
    """The compressor of the chunks of the array ``spec``."""
    return zarr_compressor(spec.compressor)
