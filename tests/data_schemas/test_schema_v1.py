"""Schema v1: golden file, declarations consistent, validators on hand-made metadata."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from data_schemas import LATEST, SCHEMA_VERSIONS, v1

GOLDEN = Path(__file__).parent / "golden" / "v1.json"


def test_schema_matches_the_golden_file() -> None:
    """A change to v1 is a new schema version: make v2/ instead of editing v1."""
    current = json.loads(json.dumps(v1.schema_as_dict()))
    if os.environ.get("DOGM_UPDATE_GOLDEN"):
        GOLDEN.write_text(json.dumps(current, indent=2) + "\n")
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


def _metadata_for(n_windows: int) -> dict[str, dict]:
    """zarr.json documents of a minimal valid store with no scenes."""
    sizes = {d.name: d.size for d in v1.WINDOW_DIMENSIONS}
    nodes: dict[str, dict] = {
        "": {
            "node_type": "group",
            "zarr_format": 3,
            "attributes": {
                "schema_version": v1.SCHEMA_VERSION,
                "config": {},
                "source": {},
                "code_version": "x",
                "counts": {"windows": n_windows},
                "scenes": [],
            },
        },
        "windows": {"node_type": "group", "zarr_format": 3, "attributes": {}},
    }
    for a in v1.WINDOW_ARRAYS:
        shape = [n_windows] + [sizes[d] for d in a.dims[1:]]
        nodes[f"windows/{a.name}"] = {
            "node_type": "array",
            "zarr_format": 3,
            "data_type": a.dtype,
            "shape": shape,
            "dimension_names": list(a.dims),
            "fill_value": a.fill_value,
            "chunk_grid": {
                "name": "regular",
                "configuration": {"chunk_shape": list(a.chunk_shape(tuple(shape)))},
            },
            "attributes": {"units": a.units},
        }
    return nodes


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(0, 50),
    victim=st.sampled_from([a.name for a in v1.WINDOW_ARRAYS]),
    field=st.sampled_from(["data_type", "dimension_names", "shape", "units", "missing"]),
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
