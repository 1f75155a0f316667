"""``dogm train`` and ``dogm evaluate`` on bad input: an unreadable or missing chunk of a
complete window, a bad checkpoint, a bad option, an unwritable run folder. Each ends with
one line naming the array and window, the file or the parameter (exit 1, no traceback),
and a failed fresh run leaves no run.json behind."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest
import torch

from data_schemas import v1
from predictor.engine import checkpoint as checkpoint_module
from tests.fixtures.cli import error_line, run_cli

torch.set_num_threads(1)

TRAIN = ("--preset", "tiny", "--split", "all", "--steps", "1", "--no-tensorboard")


@pytest.fixture()
def store(reference: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "s.zarr"
    shutil.copytree(reference, copy)
    return copy


def _chunk(store: Path, array: str, window: int) -> Path:
    ndim = len(v1.window_array(array).dims)
    return store / v1.WINDOWS_GROUP / array / v1.window_chunk_key(window, ndim)


def _damage(store: Path, array: str, windows: range, how: str) -> None:
    for w in windows:
        path = _chunk(store, array, w)
        if how == "deleted":
            path.unlink()
        else:
            path.write_bytes(os.urandom(path.stat().st_size))


#: case -> (command, array, windows damaged, how, the message's end)
CASES = {
    "train on a corrupt chunk": ("train", "inputs", range(6), "random", "is unreadable"),
    "train on a missing chunk": ("train", "flow", range(6), "deleted", "is missing"),
    "evaluate on a corrupt chunk": ("evaluate", "vehicle", range(1), "random", "is unreadable"),
    "evaluate on a missing chunk": (
        "evaluate",
        "instance_dynamic",
        range(1),
        "deleted",
        "is missing",
    ),
    "evaluate with a worker process": (
        "evaluate-workers",
        "flow_valid",
        range(1),
        "random",
        "is unreadable",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_damaged_chunk_is_named(case: str, store: Path, tmp_path: Path) -> None:
    command, array, windows, how, problem = CASES[case]
    _damage(store, array, windows, how)
    run = tmp_path / "run"
    if command == "train":
        result = run_cli("train", store, "--out", run, *TRAIN)
    else:
        workers = ["--workers", "1"] if command.endswith("workers") else []
        result = run_cli("evaluate", "copy-present", store, "--split", "all", *workers)
    line = error_line(result)
    scene = "synth-0001"  # window 0 (evaluate); training reads windows in a seeded order
    assert f"error: chunk windows/{array}/c/" in line and problem in line
    assert line.endswith(f"run dogm validate --deep {store}"), line
    if command != "train":
        key = v1.window_chunk_key(0, len(v1.window_array(array).dims))
        assert f"windows/{array}/{key} (window 0 of scene {scene}) {problem}" in line, line
    else:
        assert "(window " in line and "of scene synth-000" in line, line
        assert not (run / "run.json").exists() and not (run / "checkpoint.pt").exists()


def test_a_store_without_checksums_still_reads_absent_chunks_as_fill(store: Path) -> None:
    """Before every chunk was written, all-fill chunks were skipped: such a store reads."""
    for scene in ("synth-0001", "synth-0002"):
        meta = store / v1.SCENES_GROUP / scene / "zarr.json"
        doc = json.loads(meta.read_text())
        doc["attributes"].pop(v1.CHECKSUM_ATTRIBUTE)
        meta.write_text(json.dumps(doc))
    _damage(store, "instance_dynamic", range(6), "deleted")
    result = run_cli("evaluate", "copy-present", store, "--split", "all", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["metrics"]["num_windows"] == 6


@pytest.mark.parametrize("case", ["empty", "truncated"])
def test_a_bad_checkpoint_is_named(case: str, store: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    if case == "empty":
        run.mkdir()
        (run / "checkpoint.pt").write_bytes(b"")
        message = "checkpoint.pt is empty (0 bytes)"
    else:
        assert run_cli("train", store, "--out", run, *TRAIN).exit_code == 0
        data = (run / "checkpoint.pt").read_bytes()
        (run / "checkpoint.pt").write_bytes(data[: len(data) // 2])
        message = "(PytorchStreamReader failed reading zip archive: failed finding central "
        message += "directory): the file is truncated or not a checkpoint"
    line = error_line(run_cli("evaluate", run, store, "--split", "all"))
    assert f"{run / 'checkpoint.pt'}" in line and message in line


@pytest.mark.parametrize(
    ("option", "message"),
    [
        (("--batch-size", "0"), "batch_size must be >= 1, got 0"),
        (("--steps", "0"), "steps must be >= 1, got 0"),
        (("--workers", "-1"), "workers must be >= 0, got -1"),
        (("--device", "tpu"), "device must be auto, cpu or cuda[:i], got 'tpu'"),
    ],
)
def test_a_bad_train_option_is_named(
    option: tuple[str, str], message: str, store: Path, tmp_path: Path
) -> None:
    args = ("--preset", "tiny", "--split", "all", "--no-tensorboard")
    line = error_line(run_cli("train", store, "--out", tmp_path / "run", *args, *option))
    assert message in line
    assert not (tmp_path / "run").exists()


def test_a_read_only_run_folder(
    store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "ro" / "run"

    def read_only(obj, path):  # type: ignore[no-untyped-def]
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))

    monkeypatch.setattr(checkpoint_module, "atomic_torch_save", read_only)
    line = error_line(run_cli("train", store, "--out", run, *TRAIN))
    assert f"error: Read-only file system: {run / 'checkpoint.pt'}" in line
