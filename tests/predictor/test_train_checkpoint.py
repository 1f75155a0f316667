"""Checkpoints: atomic replacement, weights_only loading, one-line errors naming the file."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from predictor.checkpoint import load_checkpoint, load_run
from predictor.config import RunConfig, preset
from predictor.engine.checkpoint import (
    CHECKPOINT_FORMAT_VERSION,
    REQUIRED_KEYS,
    atomic_torch_save,
    save_checkpoint,
)
from predictor.errors import CheckpointError
from predictor.model import build_model


def _state(run: RunConfig) -> dict:
    model = build_model(run.model)
    opt = torch.optim.Adam(model.parameters())
    return {
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "config": run.to_json(),
        "model": model.state_dict(),
        "optimizer": opt.state_dict(),
        "step": 3,
        "epoch": 0,
        "batch_in_epoch": 3,
        "dataset_len": 10,
        "seed": 0,
        "rng_cpu": torch.get_rng_state(),
        "rng_cuda": [],
    }


def test_round_trip_and_run_loading(tmp_path: Path) -> None:
    run = preset("tiny-flow-novel")
    save_checkpoint(tmp_path / "checkpoint.pt", _state(run))
    config, model, state = load_run(tmp_path)
    assert config == run and state["step"] == 3
    assert not model.training


def test_failed_write_keeps_the_old_checkpoint(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "checkpoint.pt"
    atomic_torch_save({"a": torch.ones(2)}, path)

    def broken_save(obj, fh):  # writes half a file, then dies
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        atomic_torch_save({"a": torch.zeros(2)}, path)
    monkeypatch.undo()
    assert torch.equal(torch.load(path, weights_only=True)["a"], torch.ones(2))
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]  # no tmp file left


class _NotAllowed:
    pass


def test_bad_checkpoints_are_refused_with_the_file_name(tmp_path: Path) -> None:
    path = tmp_path / "checkpoint.pt"
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        load_checkpoint(path)
    path.write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match=f"cannot read checkpoint {path}"):
        load_checkpoint(path)
    torch.save({"format_version": 1}, path)
    with pytest.raises(CheckpointError, match="lacks"):
        load_checkpoint(path)
    state = _state(preset("tiny"))
    torch.save({**state, "format_version": 99}, path)
    with pytest.raises(CheckpointError, match="format 99"):
        load_checkpoint(path)
    # weights_only=True: arbitrary pickled objects are not executed / loaded.
    torch.save({**state, "extra": _NotAllowed()}, path)
    with pytest.raises(CheckpointError, match="cannot read"):
        load_checkpoint(path)
    # Weights of another preset do not fit the config.
    torch.save({**state, "config": preset("tiny-sem-vel").to_json()}, path)
    with pytest.raises(CheckpointError, match="do not fit"):
        load_run(tmp_path)
    with pytest.raises(ValueError, match="lacks"):
        save_checkpoint(path, {k: state[k] for k in REQUIRED_KEYS[:-1]})


def test_config_json_round_trip() -> None:
    for name in ("paper", "tiny", "predrnn", "predrnn-tiny", "flow-novel"):
        run = preset(name)
        assert RunConfig.from_json(run.to_json()) == run
    with pytest.raises(ValueError, match="model.kind"):
        RunConfig.from_dict({"preset": "x", "model": {"kind": "transformer"}})
