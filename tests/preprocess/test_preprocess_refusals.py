"""What ``dogm preprocess`` refuses before writing anything (where the store goes, what
``--overwrite`` may remove, config field types) and what it reports when writing fails (a
full disk, a read-only folder) or a scene is too short: one line naming the path, field or
scene, no traceback, the input and every other scene untouched."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import zarr.storage._local as zarr_local

from data_schemas import v1
from dogm_pipeline.storage import window_flags
from tests.fixtures.cli import error_line, run_cli
from tests.fixtures.dataroots import edited_dataroot, scene_samples, tree_state
from tests.fixtures.stores import store_arrays
from tests.fixtures.worlds import SYNTH_VERSION, small_preprocess_config


def _preprocess(root: Path, out: Path, config: Path, *extra: str | Path):  # type: ignore[no-untyped-def]
    return run_cli(
        "preprocess", root, "--version", SYNTH_VERSION, "--out", out, "--config", config, *extra
    )


# ------------------------------------------------------------------ where a store may go
def _user_folder(tmp: Path) -> Path:
    folder = tmp / "my-results"
    (folder / "plots").mkdir(parents=True)
    (folder / "notes.txt").write_text("mine")
    return folder


#: case -> (the --out path, given the world and a tmp folder; --overwrite; what the error says)
OUT_CASES = {
    "overwrite of the dataroot": (lambda w, t: w, True, "is the dataroot"),
    "overwrite of a folder inside the dataroot": (
        lambda w, t: w / "maps",
        True,
        "lies inside the dataroot",
    ),
    "overwrite of a folder holding the dataroot": (
        lambda w, t: w.parent,
        True,
        "contains the dataroot",
    ),
    "a link to the dataroot": (
        lambda w, t: (t / "link").symlink_to(w) or t / "link",
        True,
        "is the dataroot",
    ),
    "a new store inside the dataroot": (
        lambda w, t: w / "store.zarr",
        False,
        "lies inside the dataroot",
    ),
    "overwrite of a user's folder": (
        lambda w, t: _user_folder(t),
        True,
        "is not a dogm-flow store (it has no zarr.json and holds 2 entries: notes.txt, plots/)",
    ),
    "resume into a user's folder": (
        lambda w, t: _user_folder(t),
        False,
        "is not a dogm-flow store (it has no zarr.json and holds 2 entries",
    ),
    "overwrite of a file": (
        lambda w, t: (t / "f.txt").write_text("x") and t / "f.txt",
        True,
        "it is a file, not a store folder",
    ),
}


@pytest.mark.parametrize("case", list(OUT_CASES))
def test_out_is_refused(case: str, world: Path, config: Path, tmp_path: Path) -> None:
    where, overwrite, message = OUT_CASES[case]
    out = where(world, tmp_path)
    inputs, around = tree_state(world), tree_state(tmp_path)
    result = _preprocess(world, out, config, *(["--overwrite"] if overwrite else []))
    assert result.exit_code == 1
    line = error_line(result)
    assert str(out) in line and message in " ".join(line.split()), line
    assert tree_state(world) == inputs and tree_state(tmp_path) == around


def test_overwrite_refuses_a_store_holding_other_files(
    reference: Path, world: Path, config: Path, tmp_path: Path
) -> None:
    store = tmp_path / "s.zarr"
    shutil.copytree(reference, store)
    (store / "my-notes.txt").write_text("mine")
    before = tree_state(store)
    result = _preprocess(world, store, config, "--overwrite")
    assert result.exit_code == 1
    assert "it also holds entries no store has: my-notes.txt" in error_line(result)
    assert tree_state(store) == before


def test_overwrite_replaces_a_store_of_another_schema_version(
    world: Path, config: Path, tmp_path: Path
) -> None:
    """A dogm-flow store of any version is replaced; the scene then fails (here: a NaN
    translation, before any filtering) and the new store holds nothing complete."""

    def nan_translation(tables) -> None:  # type: ignore[no-untyped-def]
        tables["ego_pose"][0]["translation"] = [float("nan"), 0.0, 0.0]

    root = edited_dataroot(world, tmp_path / "root", SYNTH_VERSION, nan_translation)
    out = tmp_path / "old.zarr"
    (out / "scenes").mkdir(parents=True)
    (out / "zarr.json").write_text(
        '{"zarr_format": 3, "node_type": "group", "attributes": {"schema_version": "0"}}'
    )
    result = _preprocess(root, out, config, "--overwrite", "--scenes", "synth-0001")
    assert result.exit_code == 1
    assert "translation [nan, 0.0, 0.0] is not 3 finite numbers" in error_line(result)
    assert v1.open_store(out).attributes.schema_version == v1.SCHEMA_VERSION


def test_an_empty_folder_is_a_fine_out(world: Path, config: Path, tmp_path: Path) -> None:
    """An existing empty folder is created in (no --overwrite needed); a too-short scene is
    said so (exit 0: its DOGMs are stored, it just adds no window)."""

    def cut(tables) -> None:  # type: ignore[no-untyped-def]
        samples = scene_samples(tables, "synth-0002")
        samples[4]["next"] = ""
        scene = next(s for s in tables["scene"] if s["name"] == "synth-0002")
        scene["last_sample_token"], scene["nbr_samples"] = samples[4]["token"], 5

    root = edited_dataroot(world, tmp_path / "root", SYNTH_VERSION, cut)
    out = tmp_path / "empty"
    out.mkdir()
    result = _preprocess(root, out, config, "--scenes", "synth-0002")
    assert result.exit_code == 0, result.output
    warning = "warning: scene synth-0002: too short for one window: 5 keyframes, a window needs 7"
    assert any(warning in line for line in result.output.splitlines()), result.output
    assert run_cli("validate", out).exit_code == 0
    assert v1.open_store(out).attributes.counts.windows == 0


# --------------------------------------------------------- configs, before anything is written
CONFIG_CASES = {
    "float particle count": (
        {"filter": {"num_persistent": 1000.5}},
        "config field filter.num_persistent must be an integer, got 1000.5 (float)",
    ),
    "string particle count": (
        {"filter": {"num_birth": "many"}},
        "config field filter.num_birth must be an integer, got 'many' (str)",
    ),
    "number for a switch": (
        {"filter": {"static_refutation": 1}},
        "config field filter.static_refutation must be true or false, got 1",
    ),
    "string in the sensor section": (
        {"filter": {"sensor": {"occupied_mass": "high"}}},
        "config field filter.sensor.occupied_mass must be a number, got 'high'",
    ),
    "flow mode of the wrong type": (
        {"ground_truth": {"flow_mode": 3}},
        "config field ground_truth.flow_mode must be one of 'centroid', 'rigid', got 3",
    ),
    "a section that is not an object": (
        {"allocentric": [3]},
        "config section 'allocentric' must be a JSON object",
    ),
    "a value out of range": (
        {"filter": {"num_persistent": 0}},
        "num_persistent must be in [1, 2**30], got 0",
    ),
}


@pytest.mark.parametrize("case", list(CONFIG_CASES))
def test_bad_config_field_is_named_and_nothing_is_written(
    case: str, world: Path, tmp_path: Path
) -> None:
    change, message = CONFIG_CASES[case]
    data = small_preprocess_config()
    for section, values in change.items():
        data[section] = (
            {**data.get(section, {}), **values} if isinstance(values, dict) else values  # type: ignore[dict-item]
        )
    config = tmp_path / "bad.json"
    config.write_text(json.dumps(data))
    out = tmp_path / "s.zarr"
    result = _preprocess(world, out, config)
    assert result.exit_code == 1
    assert message in error_line(result)
    assert not out.exists()


# ------------------------------------------------------------------- when writing fails
def _failing_put(monkeypatch: pytest.MonkeyPatch, code: int, when: str) -> None:
    """Make zarr's file writes fail with ``code`` for every path containing ``when``."""
    put = zarr_local._put

    def failing(path: Path, value, exclusive: bool = False):  # type: ignore[no-untyped-def]
        if when in str(path):
            raise OSError(code, os.strerror(code), str(path))
        return put(path, value, exclusive=exclusive)

    monkeypatch.setattr(zarr_local, "_put", failing)


def test_a_full_disk_during_a_chunk_write(
    reference: Path, world: Path, config: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ENOSPC while synth-0001's second window is written: the scene fails in one line,
    nothing of it looks complete, synth-0002 stays as it was."""
    store = tmp_path / "s.zarr"
    shutil.copytree(reference, store)
    shutil.rmtree(store / "scenes" / "synth-0001")  # so that the run redoes this scene
    before = store_arrays(store)
    _failing_put(monkeypatch, errno.ENOSPC, "windows/inputs/c/1/")
    result = _preprocess(world, store, config)
    assert result.exit_code == 1
    line = error_line(result)
    assert "scene synth-0001 failed: writing the store" in line
    assert f"No space left on device ({store}/windows/inputs/c/1/0/0/0/0" in line
    monkeypatch.undo()
    assert not (store / "scenes" / "synth-0001").exists()
    assert not list((store / "scenes").glob("*.partial"))
    flags = window_flags(store)
    assert not flags[:3].any() and flags[3:].all()
    after = store_arrays(store)
    for key, value in before.items():
        if key.startswith("scenes/synth-0002") or key in ("windows/scene_name", "windows/split"):
            np.testing.assert_array_equal(after[key], value, err_msg=key)
        if key.startswith("windows/") and key != "windows/window_complete":
            np.testing.assert_array_equal(after[key][3:], value[3:], err_msg=key)
    problems = run_cli("validate", store, "--json")
    assert problems.exit_code == 1 and "scenes/synth-0001" in problems.output


def test_a_read_only_output_folder(
    world: Path, config: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "ro" / "s.zarr"
    _failing_put(monkeypatch, errno.EROFS, str(tmp_path / "ro"))
    result = _preprocess(world, out, config)
    assert result.exit_code == 1
    line = error_line(result)
    assert f"cannot create the store {out}: Read-only file system" in line
    assert f"check that {out.parent} is a writable folder" in line
    assert not out.exists()
