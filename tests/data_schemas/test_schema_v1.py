"""Schema v1: golden file, declarations consistent, validators on hand-made metadata."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from data_schemas import LATEST, SCHEMA_VERSIONS, v1

GOLDEN = Path(__file__).parent / "golden" / "v1.json"


def test_schema_matches_the_golden_file() -> None:
    """A change to v1 is a new schema version: make v2/ instead of editing v1. The golden
    file is rewritten only by ``make golden`` (tests/data_schemas/write_golden.py)."""
    current = json.loads(json.dumps(v1.schema_as_dict()))
    assert current == json.loads(GOLDEN.read_text())


def test_versions_registry() -> None:
    assert LATEST is v1 and SCHEMA_VERSIONS[v1.SCHEMA_VERSION] is v1


def test_dimensions_are_consistent_within_each_group() -> None:
    for dims, arrays in (
        (v1.WINDOW_DIMENSIONS, v1.WINDOW_ARRAYS),
        (v1.SCENE_DIMENSIONS, v1.SCENE_ARRAYS),
    ):
        names = {d.name for d in dims}
        for a in arrays:
            assert set(a.dims) <= names, a.name
            assert a.chunks[0] in (1, None)
    assert len({a.name for a in v1.WINDOW_ARRAYS}) == len(v1.WINDOW_ARRAYS)
    assert v1.window_array("inputs").dims[2] == "input_channel"
    assert len(v1.INPUT_CHANNELS) == {d.name: d.size for d in v1.WINDOW_DIMENSIONS}["input_channel"]


def _array_meta(spec: v1.ArraySpec, shape: list[int]) -> dict:
    """The zarr.json of an array of ``spec`` as a conforming writer makes it."""
    serializer: dict = {"name": v1.serializer_name(spec.dtype)}
    if serializer["name"] == "bytes":
        serializer["configuration"] = {"endian": "little"}
    return {
        "node_type": "array",
        "zarr_format": 3,
        "data_type": spec.dtype,
        "shape": shape,
        "dimension_names": list(spec.dims),
        "fill_value": spec.fill_value,
        "chunk_grid": {
            "name": "regular",
            "configuration": {"chunk_shape": list(spec.chunk_shape(tuple(shape)))},
        },
        "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
        "codecs": [serializer, spec.compressor.metadata(spec.dtype)],
        "attributes": v1.array_attributes(spec),
    }


def _metadata_for(n_windows: int) -> dict[str, dict]:
    """zarr.json documents of a minimal valid store: one committed scene of n windows."""
    sizes = {d.name: d.size for d in v1.WINDOW_DIMENSIONS}
    keyframes = n_windows + v1.WINDOW_FRAMES - 1
    scene = {"name": "s", "split": "train", "keyframes": keyframes}
    scene.update(window_start=0, window_stop=n_windows)
    gt = {"include_two_wheelers": False, "flow_mode": "centroid"}
    gt.update(dynamic_speed_mps=0.5, positive_coverage=0.5)
    nodes: dict[str, dict] = {
        "": {
            "node_type": "group",
            "zarr_format": 3,
            "attributes": {
                "schema_version": v1.SCHEMA_VERSION,
                "config": {"ground_truth": gt},
                "source": {"dataroot": "/data", "version": "v1.0-test"},
                "code_version": "x",
                "counts": {"scenes": 1, "windows": n_windows},
                "scenes": [scene],
            },
        },
        "windows": {"node_type": "group", "zarr_format": 3, "attributes": {}},
        "scenes": {"node_type": "group", "zarr_format": 3, "attributes": {}},
        "scenes/s": {
            "node_type": "group",
            "zarr_format": 3,
            "attributes": {
                "complete": True,
                "window_start": 0,
                "window_stop": n_windows,
                "grid_size_cells": 8,
                "grid_resolution_m": 0.1,
                "lidar_rate": "keyframes",
                "num_lidar_sweeps": keyframes,
            },
        },
    }
    for a in v1.WINDOW_ARRAYS:
        nodes[f"windows/{a.name}"] = _array_meta(a, [n_windows] + [sizes[d] for d in a.dims[1:]])
    scene_sizes = {d.name: d.size for d in v1.SCENE_DIMENSIONS}
    scene_sizes.update(keyframe=keyframes, scene_instance=2, filter_row=8, filter_col=8)
    for a in v1.SCENE_ARRAYS:
        nodes[f"scenes/s/{a.name}"] = _array_meta(a, [scene_sizes[d] for d in a.dims])
    return nodes


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(0, 50),
    victim=st.sampled_from([a.name for a in v1.WINDOW_ARRAYS]),
    field=st.sampled_from(
        ["data_type", "dimension_names", "shape", "units", "codecs", "chunk_keys", "missing"]
    ),
)
def test_metadata_round_trip_and_each_corruption_is_located(
    n: int, victim: str, field: str
) -> None:
    nodes = _metadata_for(n)
    assert v1.validate_metadata(json.loads(json.dumps(nodes))) == []
    meta = nodes[f"windows/{victim}"]
    if field == "data_type":
        meta["data_type"] = "float32" if meta["data_type"] != "float32" else "int8"
    elif field == "dimension_names":
        meta["dimension_names"] = list(reversed(meta["dimension_names"])) + ["extra"]
    elif field == "shape":
        meta["shape"] = [n + 1] + meta["shape"][1:]
    elif field == "units":
        meta["attributes"]["units"] = "furlongs"
    elif field == "codecs":
        meta["codecs"][1]["configuration"]["cname"] = "zlib"
    elif field == "chunk_keys":
        meta["chunk_key_encoding"] = {"name": "v2", "configuration": {"separator": "."}}
    else:
        del nodes[f"windows/{victim}"]
    problems = v1.validate_metadata(nodes)
    assert problems
    assert any(p.location == f"windows/{victim}" for p in problems), problems


def test_a_store_of_another_version_is_named() -> None:
    nodes = _metadata_for(1)
    nodes[""]["attributes"]["schema_version"] = "7"
    [p] = v1.validate_metadata(nodes)
    assert p.location == "/attributes/schema_version" and "'7'" in p.message


def test_window_value_checks() -> None:
    inputs = np.zeros((3, 6, 4, 4), np.float16)
    inputs[:, 0] = 1.0
    ok = {
        "inputs": inputs,
        "vehicle": np.zeros((5, 4, 4)),
        "flow": np.zeros((4, 2, 4, 4)),
        "flow_valid": np.zeros((4, 4, 4), bool),
        "instance": np.zeros((5, 4, 4), np.int32),
        "instance_token": np.array([""] * 256, dtype=object),
        "instance_dynamic": np.zeros(256, bool),
    }
    assert v1.check_window_values(ok, 0) == []
    bad = dict(ok, inputs=inputs * 2, instance=np.full((5, 4, 4), 300, np.int32))
    msgs = [str(p) for p in v1.check_window_values(bad, 4)]
    assert any(m.startswith("windows/inputs[4]: probability channels outside") for m in msgs)
    assert any(m.startswith("windows/instance[4]: ids outside") for m in msgs)


@pytest.mark.parametrize("level", [1, 3, 5, 9])
def test_the_compression_level_is_the_writers_choice(level: int) -> None:
    """A blosc chunk's header says how to decode it whatever the level, so any level 1-9
    validates (stores of before 2026-12-18 have level 3 on the scene grids, the writer now
    level 1); the other compressor settings are compared as declared."""
    nodes = _metadata_for(2)
    for name in ("scenes/s/states", "windows/inputs", "windows/vehicle"):
        nodes[name]["codecs"][1]["configuration"]["clevel"] = level
    assert v1.validate_metadata(json.loads(json.dumps(nodes))) == []


@pytest.mark.parametrize(
    ("array", "key", "value", "allowed"),
    [("scenes/s/velocity", "clevel", v, "1..9") for v in (0, 10, "3", 3.0, True, None)]
    + [
        ("windows/flow", "blocksize", v, "0..2147483647") for v in (-1, 2**31, "0", 1.0, True, None)
    ],
)
def test_a_writer_setting_blosc_does_not_take_is_named(
    array: str, key: str, value: object, allowed: str
) -> None:
    nodes = _metadata_for(2)
    nodes[array]["codecs"][1]["configuration"][key] = value
    problems = v1.validate_metadata(json.loads(json.dumps(nodes)))
    assert [p.location for p in problems] == [array], problems
    assert key in str(problems[0]) and allowed in str(problems[0])


@pytest.mark.parametrize("blocksize", [0, 65536, 1 << 20, 1 << 24])
def test_the_block_size_is_the_writers_choice(blocksize: int) -> None:
    """A blosc chunk's header records its block size, so any size validates (stores of
    before 2026-12-18's fifth session have blosc's automatic blocks, 0; the writer now 1 MiB
    for zstd)."""
    nodes = _metadata_for(2)
    for name in ("scenes/s/states", "windows/inputs", "windows/flow"):
        nodes[name]["codecs"][1]["configuration"]["blocksize"] = blocksize
    assert v1.validate_metadata(json.loads(json.dumps(nodes))) == []


def test_the_zstd_compressors_write_whole_mib_blocks() -> None:
    for spec in (v1.BLOSC_ZSTD1, v1.BLOSC_ZSTD3):
        assert spec.config["blocksize"] == 1 << 20
    assert v1.BLOSC_LZ4.config["blocksize"] == 0  # lz4 gains nothing from larger blocks


def test_the_scene_grids_are_written_at_level_1_the_rest_at_their_declared_level() -> None:
    levels = {a.name: a.compressor.config["clevel"] for a in v1.SCENE_ARRAYS}
    assert {n for n, lv in levels.items() if lv == 1} == {
        "states", "velocity", "velocity_cov", "velocity_valid",
    }  # fmt: skip
    assert v1.window_array("inputs").compressor == v1.BLOSC_LZ4
