"""``dogm regen-flow`` on a damaged store refuses in one line and changes nothing; a run that
fails while staging leaves the store as it was, one interrupted in its swap is completed by
the next run (arrays, checksums and config together)."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from data_schemas import v1
from dogm_pipeline.preprocess import regen as regen_module
from dogm_pipeline.storage import regen as swap_module
from tests.fixtures.cli import error_line, run_cli
from tests.fixtures.dataroots import tree_state
from tests.fixtures.stores import store_arrays
from tests.fixtures.worlds import SYNTH_VERSION


def _regen(store: Path, world: Path, *extra: str):  # type: ignore[no-untyped-def]
    return run_cli("regen-flow", store, "--dataroot", world, "--version", SYNTH_VERSION, *extra)


@pytest.fixture()
def store(reference: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "s.zarr"
    shutil.copytree(reference, copy)
    return copy


DAMAGES = {
    "random bytes in a scene chunk": (
        "scenes/synth-0001/states/c/3/0/0/0",
        "scenes/synth-0001/states[3]: chunk c/3/0/0/0 (keyframe 3) is corrupt",
    ),
    "a deleted window chunk": (
        "windows/inputs/c/4/0/0/0/0",
        "windows/inputs[4]: chunk c/4/0/0/0/0 (window 4 of scene synth-0002) is missing",
    ),
}


@pytest.mark.parametrize("case", list(DAMAGES))
def test_regen_refuses_a_damaged_store(case: str, store: Path, world: Path) -> None:
    rel, message = DAMAGES[case]
    if "deleted" in case:
        (store / rel).unlink()
    else:
        (store / rel).write_bytes(os.urandom((store / rel).stat().st_size))
    before = tree_state(store)
    line = error_line(_regen(store, world))
    assert f"store {store} has damaged chunks, regen-flow refused: {message}" in line
    assert f"see dogm validate --deep {store}" in line
    assert tree_state(store) == before


def test_a_failure_while_staging_leaves_the_store_as_it_was(
    store: Path, world: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    before = store_arrays(store)
    calls = []
    write = regen_module.write_staged

    def full_disk(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(store / "regen.partial"))
        return write(*args, **kwargs)

    monkeypatch.setattr(regen_module, "write_staged", full_disk)
    line = error_line(_regen(store, world, "--flow", "rigid"))
    assert (
        f"scene synth-0001 failed: writing the store {store} failed: No space left on device "
        f"({store}/regen.partial)" in line
    )
    assert line.endswith("the store is unchanged")
    monkeypatch.undo()
    after = store_arrays(store)
    for key, value in before.items():
        np.testing.assert_array_equal(after[key], value, err_msg=key)
    assert v1.open_store(store).attributes.ground_truth.flow_mode == "centroid"
    result = run_cli("validate", store, "--json")
    assert result.exit_code == 0
    assert [p["location"] for p in json.loads(result.stdout)] == ["regen.partial"]  # a note
    assert _regen(store, world).exit_code == 0
    assert not (store / "regen.partial").exists()


def test_a_swap_interrupted_half_way_is_completed_by_the_next_run(
    store: Path, reference: Path, world: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = []
    replace = os.replace

    def killed(src, dst):  # type: ignore[no-untyped-def]
        calls.append(dst)
        if len(calls) == 4:  # the journal, then one array moved out and in, then the kill
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(dst))
        return replace(src, dst)

    # only the swap's renames fail (zarr's own writes rename files too)
    monkeypatch.setattr(swap_module, "os", SimpleNamespace(replace=killed))
    error_line(_regen(store, world, "--flow", "rigid"))
    monkeypatch.undo()
    result = run_cli("validate", store, "--json")
    assert result.exit_code == 1
    assert "regen.journal.json" in [p["location"] for p in json.loads(result.stdout)]
    # the next run (without --flow) completes the swap with its config, then regenerates
    result = _regen(store, world)
    assert result.exit_code == 0, result.output
    assert "(rigid flow)" in result.output
    assert run_cli("validate", store, "--deep").exit_code == 0
    assert v1.open_store(store).attributes.ground_truth.flow_mode == "rigid"
    # rigid flow changes the flow only (tests/preprocess/test_preprocess_store.py)
    got, want = store_arrays(store), store_arrays(reference)
    for key, value in want.items():
        if key != "windows/flow":
            np.testing.assert_array_equal(got[key], value, err_msg=key)
    assert not np.array_equal(got["windows/flow"], want["windows/flow"])
