"""The window and grid format has one owner: data_schemas.v1 (layout, codecs, attributes,
open_store), and no other module spells its numbers."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from data_schemas import v1
from data_schemas.errors import StoreError

ROOT = Path(__file__).resolve().parents[2]

#: Numbers of the window and grid format (CONVENTIONS.md §1-§2): 7 keyframes, 240 cells of
#: 0.25 m, 60 m. Outside data_schemas they may only appear as other quantities, in the files
#: below (each with the reason), never in the stages that build or read windows.
FORMAT_NUMBERS = {7, 240, 0.25, 60}
OTHER_QUANTITIES = {
    "dogm_pipeline/synthetic": "world geometry (road widths, poles, box records of 7 values)",
    "dogm_pipeline/filter/config.py": "filter settings (azimuth step, obstacle height, ages)",
    "predictor/baselines/predrnn.py": "the 7 gates of an ST-LSTM cell",
    "dogm_pipeline/semantics/camera/bev_encoder.py": "the 7 x 7 stem convolution of ResNet-18",
    "predictor/synthetic.py": "box sizes of the synthetic windows, in cells",
    "dogm_pipeline/render/style.py": "type sizes of the figures, in points",
    "predictor/benchmark/summary.py": "the benchmark's bars, gains of IoU over copy-present",
}


def _format_numbers(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    return [
        f"{path.name}:{node.lineno}: {node.value!r}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and not isinstance(node.value, bool)
        and isinstance(node.value, int | float)
        and node.value in FORMAT_NUMBERS
    ]


def test_no_module_outside_data_schemas_spells_the_window_or_grid() -> None:
    found = []
    for package in ("dogm_pipeline", "predictor", "cli"):
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if any(rel == k or rel.startswith(k + "/") for k in OTHER_QUANTITIES):
                continue
            found += [f"{rel}: {hit}" for hit in _format_numbers(path)]
    assert found == [], "take these from data_schemas.v1:\n" + "\n".join(found)


def test_the_scan_finds_a_literal(tmp_path: Path) -> None:
    """The check above can fail: a window literal in a module is found."""
    module = tmp_path / "probe.py"
    module.write_text("frames = scene[w : w + 7]\ngrid = 0.25\nok = 7.5\n")
    assert sorted(_format_numbers(module)) == ["probe.py:1: 7", "probe.py:2: 0.25"]


def test_window_layout() -> None:
    assert v1.window_count(40) == 34
    assert v1.window_count(v1.WINDOW_FRAMES) == 1
    assert v1.window_count(v1.WINDOW_FRAMES - 1) == 0
    assert list(v1.window_keyframes(33)) == list(range(33, 40))
    assert v1.present_keyframe(0) == v1.PRESENT_INDEX == 2
    assert v1.FRAME_OFFSETS == (-2, -1, 0, 1, 2, 3, 4)
    assert (v1.INPUT_FRAMES, v1.TARGET_FRAMES, v1.FUTURE_FRAMES) == (3, 5, 4)
    assert v1.GRID_CELLS * v1.GRID_RESOLUTION_M == v1.GRID_LENGTH_M == 60.0
    assert v1.INPUT_CHANNELS[:3] == ("unknown", "dynamic", "static")  # the paper's R, G, B


def test_declared_codecs_match_what_the_store_writes(tmp_path: Path) -> None:
    """Each array of a written store carries exactly the codecs the schema declares."""
    from dogm_pipeline.storage import create_store
    from tests.fixtures.stores import ATTRS, plans

    create_store(tmp_path / "s.zarr", plans(8), ATTRS)
    for spec in v1.WINDOW_ARRAYS:
        meta = json.loads((tmp_path / "s.zarr" / "windows" / spec.name / "zarr.json").read_text())
        assert v1.codec_problems(meta["codecs"], spec.dtype, spec.compressor) == [], spec.name
        assert meta["chunk_key_encoding"]["configuration"]["separator"] == "/"
    other = v1.BLOSC_LZ4 if v1.window_array("vehicle").compressor != v1.BLOSC_LZ4 else None
    assert other is not None
    meta = json.loads((tmp_path / "s.zarr" / "windows" / "vehicle" / "zarr.json").read_text())
    assert v1.codec_problems(meta["codecs"], "float16", other)  # another compressor is named


def test_open_store_checks_the_version_and_types_the_attributes(tmp_path: Path) -> None:
    from dogm_pipeline.storage import create_store
    from tests.fixtures.stores import ATTRS, plans

    path = tmp_path / "s.zarr"
    create_store(path, plans(8, 9), ATTRS)
    store = v1.open_store(path)
    assert [s.name for s in store.attributes.scenes] == ["scene-0000", "scene-0001"]
    assert store.attributes.scenes[1].window_start == 2
    assert store.attributes.ground_truth.flow_mode == "centroid"
    assert store.attributes.counts.windows == 5
    doc = json.loads((path / "zarr.json").read_text())
    doc["attributes"]["schema_version"] = "9"
    (path / "zarr.json").write_text(json.dumps(doc))
    with pytest.raises(StoreError, match="schema version '9'"):
        v1.open_store(path)
    doc["attributes"]["schema_version"] = v1.SCHEMA_VERSION
    del doc["attributes"]["config"]["ground_truth"]
    doc["attributes"]["scenes"][1].update(window_start=3, window_stop=6)
    (path / "zarr.json").write_text(json.dumps(doc))
    with pytest.raises(StoreError, match="ground_truth.*window_start 3, expected 2"):
        v1.open_store(path)
    with pytest.raises(StoreError, match="is not a dogm-flow store"):
        v1.open_store(tmp_path)
