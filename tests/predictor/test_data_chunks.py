"""The loader's direct chunk decoding equals zarr's reads, and falls back to zarr otherwise."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import zarr
from zarr.codecs import ZstdCodec

from data_schemas import v1
from dogm_pipeline.storage import (
    begin_scene,
    create_store,
    open_windows,
    write_window,
)
from predictor.data.chunks import WindowChunkReader
from tests.fixtures.stores import ATTRS, make_window, plans


def test_direct_reads_equal_zarr_reads(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    ps = plans(9)
    create_store(path, ps, ATTRS)
    begin_scene(path, ps[0])
    group = open_windows(path)
    for w in range(2):  # window 2 never written (scene not committed): reads as the fill value
        write_window(group, w, make_window(w))
    for name in ("inputs", "vehicle", "flow", "flow_valid", "instance", "instance_dynamic"):
        reader = WindowChunkReader(path / v1.WINDOWS_GROUP / name)
        assert reader.direct, name
        arr = zarr.open_array(str(path / v1.WINDOWS_GROUP / name), mode="r")
        for i in range(3):
            got = reader.read(i)
            np.testing.assert_array_equal(got, arr[i], err_msg=f"{name}[{i}]")
            assert got.dtype == arr.dtype


@pytest.mark.parametrize("layout", ["chunks", "compressor"])
def test_other_layouts_fall_back_to_zarr(tmp_path: Path, layout: str) -> None:
    """An array laid out otherwise than the schema declares is read through zarr."""
    chunks, compressors = (2, 4, 4), "auto"
    if layout == "compressor":  # one window per chunk, but zstd instead of the declared blosc
        chunks, compressors = (1, 4, 4), [ZstdCodec(level=3)]
    arr = zarr.create_array(
        str(tmp_path / "vehicle"),
        shape=(3, 4, 4),
        chunks=chunks,
        dtype="float16",
        compressors=compressors,
    )
    arr[:] = np.arange(48, dtype=np.float16).reshape(3, 4, 4)
    reader = WindowChunkReader(tmp_path / "vehicle")
    assert not reader.direct
    np.testing.assert_array_equal(reader.read(2), arr[2])
    meta = json.loads((tmp_path / "vehicle" / "zarr.json").read_text())
    assert meta["chunk_grid"]["configuration"]["chunk_shape"] == list(chunks)
