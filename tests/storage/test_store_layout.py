"""Store layout: commit protocol, validation problems with locations, xarray, resume checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from dogm_pipeline.errors import StoreError
from dogm_pipeline.storage import (
    begin_scene,
    check_compatible,
    commit_scene,
    create_store,
    open_windows,
    read_window_arrays,
    scene_is_finished,
    summarize_store,
    validate_store,
    window_flags,
    write_window,
)
from dogm_pipeline.storage.regen import (
    GROUND_TRUTH_ARRAYS,
    JOURNAL,
    begin_staging,
    commit_staging,
    finish_interrupted_swap,
    write_staged,
)
from tests.fixtures.stores import ATTRS, make_scene, make_window, plans


def _write_scene(path: Path, plan, seed0: int = 0) -> None:
    begin_scene(path, plan)
    group = open_windows(path)
    for w in range(plan.num_windows):
        write_window(group, plan.window_start + w, make_window(seed0 + w))
    commit_scene(path, plan, make_scene(plan.keyframes))


@pytest.fixture()
def store(tmp_path: Path):
    path = tmp_path / "s.zarr"
    ps = plans(8, 9)  # 2 + 3 windows
    create_store(path, ps, ATTRS)
    for p in ps:
        _write_scene(path, p, seed0=10 * p.window_start)
    return path, ps


def test_complete_store_validates_and_opens_as_one_xarray_dataset(store) -> None:
    path, ps = store
    assert validate_store(path) == []
    ds = xr.open_zarr(path, group="windows", consolidated=False)
    assert ds.sizes["window"] == 5
    assert ds["inputs"].dims == ("window", "input_time", "input_channel", "row", "col")
    assert ds["flow"].dims == ("window", "flow_time", "vector", "row", "col")
    assert ds["vehicle"].dims == ("window", "target_time", "row", "col")
    assert ds["flow"].attrs["units"] == "cells"
    assert ds["inputs"].attrs["channel_names"][0] == "unknown"
    assert list(ds["split"].values) == ["train"] * 2 + ["val"] * 3
    assert ds["window_complete"].values.all()
    s = summarize_store(path)
    assert s["windows_complete"] == 5 and s["scenes_committed"] == 2
    assert s["windows_complete_per_split"] == {"train": 2, "val": 3}


def test_window_round_trip_is_exact_at_float16(store) -> None:
    path, _ = store
    w = make_window(20)
    got = read_window_arrays(
        path, 2, ["inputs", "flow", "instance", "instance_token", "sample_token"]
    )
    np.testing.assert_array_equal(got["inputs"], w.inputs.astype(np.float16))
    np.testing.assert_array_equal(got["flow"], w.flow.astype(np.float16))
    np.testing.assert_array_equal(got["instance"], w.instance)
    assert list(got["instance_token"][:2]) == ["", "inst-a"]
    assert list(got["sample_token"]) == [f"s20-{i}" for i in range(7)]


def test_validate_reports_every_problem_with_its_location(store) -> None:
    path, ps = store
    meta = path / "windows" / "flow" / "zarr.json"
    doc = json.loads(meta.read_text())
    doc["dimension_names"] = ["window", "t", "vector", "row", "col"]
    doc["attributes"]["units"] = "m"
    meta.write_text(json.dumps(doc))
    (path / "scenes" / ps[1].name).rename(path / "scenes" / f"{ps[1].name}.partial")
    problems = validate_store(path)
    text = "\n".join(str(p) for p in problems)
    assert "windows/flow: dimension_names" in text
    assert "windows/flow: attribute units 'm'" in text
    assert f"scenes/{ps[1].name}.partial: partially written scene" in text
    assert f"scenes/{ps[1].name}: scene missing" in text
    assert "windows of uncommitted scene" in text


def test_validate_finds_bad_values(store) -> None:
    path, _ = store
    group = open_windows(path)
    bad = make_window(0)
    bad.flow[0, 0, 0, 0] = 5.0  # flow where flow_valid is false
    bad.instance_dynamic[0] = True
    write_window(group, 1, bad)
    problems = [str(p) for p in validate_store(path)]
    assert "windows/flow[1]: non-zero flow where flow_valid is false" in problems
    assert "windows/instance_dynamic[1]: slot 0 marked dynamic" in problems


def test_incomplete_scene_is_not_finished_and_its_windows_not_complete(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    ps = plans(8)
    create_store(path, ps, ATTRS)
    begin_scene(path, ps[0])
    write_window(open_windows(path), 0, make_window(0))  # killed before the commit
    assert not scene_is_finished(path, ps[0])
    assert not window_flags(path).any()
    problems = [str(p) for p in validate_store(path)]
    assert any("scene missing" in p for p in problems)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ("schema", "schema version '0'"),
        ("config", r"another config \(differs in \['ground_truth.flow_mode'\]\)"),
        ("source", "made from source"),
        ("scenes", "other scenes"),
    ],
)
def test_resume_refuses_another_store(store, change: str, match: str) -> None:
    path, ps = store
    attrs = json.loads(json.dumps(ATTRS))
    if change == "schema":
        doc = json.loads((path / "zarr.json").read_text())
        doc["attributes"]["schema_version"] = "0"
        (path / "zarr.json").write_text(json.dumps(doc))
    elif change == "config":
        attrs["config"]["ground_truth"]["flow_mode"] = "rigid"
    elif change == "source":
        attrs["source"]["version"] = "v1.0-other"
    else:
        ps = ps[:1]
    with pytest.raises(StoreError, match=match):
        check_compatible(path, attrs, ps)
    check_compatible(path, ATTRS, plans(8, 9)) if change != "schema" else None


def test_regen_swap_is_atomic_and_resumes_after_a_kill(store) -> None:
    path, _ = store
    staging = begin_staging(path, 5)
    w = make_window(99)
    values = {n: getattr(w, n) for n in GROUND_TRUTH_ARRAYS}
    values["vehicle"] = values["vehicle"] * 0.5
    for i in range(5):
        write_staged(staging, i, values)
    # a kill in the middle of the swap: journal written, two arrays swapped
    (path / JOURNAL).write_text(
        json.dumps({"arrays": [f"windows/{n}" for n in GROUND_TRUTH_ARRAYS]})
    )
    (path / "regen.old" / "windows").mkdir(parents=True)
    for name in GROUND_TRUTH_ARRAYS[:2]:
        (path / "windows" / name).rename(path / "regen.old" / "windows" / name)
        (path / "regen.partial" / "windows" / name).rename(path / "windows" / name)
    assert finish_interrupted_swap(path)
    assert not (path / JOURNAL).exists() and not (path / "regen.partial").exists()
    got = read_window_arrays(path, 3, ["vehicle", "instance"])
    np.testing.assert_array_equal(got["vehicle"], values["vehicle"].astype(np.float16))
    assert validate_store(path) == []
    # and a clean run
    staging = begin_staging(path, 5)
    for i in range(5):
        write_staged(staging, i, {n: getattr(make_window(1), n) for n in GROUND_TRUTH_ARRAYS})
    commit_staging(path)
    assert read_window_arrays(path, 0, ["vehicle"])["vehicle"].max() == 1.0


def test_creation_is_atomic_and_stray_temporaries_are_cleaned(tmp_path: Path) -> None:
    from dogm_pipeline.storage import remove_stale_partials

    path = tmp_path / "s.zarr"
    # a creation killed half way leaves only the sibling folder, never a store at `path`
    (tmp_path / "s.zarr.creating" / "windows").mkdir(parents=True)
    create_store(path, plans(8), ATTRS)
    assert not (tmp_path / "s.zarr.creating").exists()
    assert validate_store(path)[0].message.startswith("scene missing")
    # zarr's own write temporaries (files) and a staged scene (folder) left by a kill
    (path / "scenes" / "zarr.json.0123abcd.partial").write_bytes(b"{")
    (path / "scenes" / "scene-0000.partial").mkdir()
    assert sorted(remove_stale_partials(path)) == [
        "scene-0000.partial",
        "zarr.json.0123abcd.partial",
    ]


def test_a_scene_written_keyframe_by_keyframe_is_the_stacked_scene(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Stacked, keyframe-listed and streamed (SceneWriter) scenes: the same chunk files."""
    import dataclasses

    import zarr

    from data_schemas import v1
    from dogm_pipeline.storage import SceneWriter, zarr_store

    # batches of 2 (states, instance), 3 (vehicle) and 6 (velocity_valid) of the 8 keyframes
    monkeypatch.setattr(zarr_store, "_KEYFRAME_BATCH_BYTES", 7000)
    rng = np.random.default_rng(3)
    stacked = make_scene(8)
    stacked = dataclasses.replace(
        stacked,
        states=rng.random(stacked.states.shape, dtype=np.float32),
        velocity_valid=rng.random(stacked.velocity_valid.shape) < 0.5,
        instance=rng.integers(0, 3, stacked.instance.shape, dtype=np.int32),
    )
    names = ("states", "velocity", "velocity_cov", "velocity_valid", "vehicle", "instance")
    by_keyframe = dataclasses.replace(stacked, **{n: list(getattr(stacked, n)) for n in names})

    def streamed(path: Path, plan) -> None:  # type: ignore[no-untyped-def]
        writer = SceneWriter(path, plan)
        for k in range(plan.keyframes):
            writer.add_keyframe({n: getattr(stacked, n)[k] for n in names})
        for n, value in stacked.fields().items():
            if n not in names:
                writer.write(n, value)
        writer.commit(stacked.attributes)

    records = []
    for name, scene in (("a.zarr", stacked), ("b.zarr", by_keyframe), ("c.zarr", None)):
        path = tmp_path / name
        ps = plans(8)
        create_store(path, ps, ATTRS)
        begin_scene(path, ps[0])
        for w in range(ps[0].num_windows):
            write_window(open_windows(path), w, make_window(w))
        if scene is None:
            streamed(path, ps[0])
        else:
            commit_scene(path, ps[0], scene)
        assert not validate_store(path)
        group = zarr.open_group(str(path / v1.SCENES_GROUP / ps[0].name), mode="r")
        records.append((group.attrs[v1.CHECKSUM_ATTRIBUTE], {n: group[n][...] for n in names}))
    for other in records[1:]:
        assert other[0] == records[0][0]  # the same chunk files, CRC for CRC
        for n in names:
            np.testing.assert_array_equal(other[1][n], records[0][1][n], err_msg=n)
    torn = dataclasses.replace(by_keyframe, vehicle=[np.zeros((32, 32))] * 7 + [np.zeros((3, 3))])
    with pytest.raises(ValueError, match="vehicle: keyframe 7 has shape"):
        commit_scene(tmp_path / "b.zarr", plans(8)[0], torn)


def test_a_streamed_scene_short_of_keyframes_is_not_committed(tmp_path: Path) -> None:
    """A scene whose keyframes stop early (a failed filter) refuses to commit; abort leaves
    neither the scene nor its staged folder, and its windows stay incomplete."""
    from dogm_pipeline.storage import SceneWriter

    path = tmp_path / "s.zarr"
    ps = plans(8)
    create_store(path, ps, ATTRS)
    begin_scene(path, ps[0])
    scene = make_scene(8)
    writer = SceneWriter(path, ps[0])
    for k in range(5):
        writer.add_keyframe({"states": scene.states[k], "vehicle": scene.vehicle[k]})
    for n, value in scene.fields().items():
        if n not in ("states", "vehicle"):
            writer.write(n, value)
    with pytest.raises(StoreError, match="5 keyframes of states written, the store planned 8"):
        writer.commit(scene.attributes)
    writer.abort()
    assert [p.name for p in (path / "scenes").iterdir()] == ["zarr.json"]  # the group's own
    assert not window_flags(path).any()
    assert not scene_is_finished(path, ps[0])
