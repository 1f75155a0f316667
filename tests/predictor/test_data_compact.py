"""Compact batches (float16 as stored, uint8 instance ids): less than half the bytes, the
same values once ``WindowBatch.to`` converts them, and the same training run."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import zarr

from predictor.config import preset
from predictor.data.batch import BATCH_DTYPES, COMPACT_DTYPES, WindowBatch
from predictor.data.dataset import WindowDataset, collate_windows
from predictor.errors import StoreError
from predictor.train import TrainConfig, train


def _fields(batch: WindowBatch) -> dict[str, torch.Tensor]:
    return {f.name: getattr(batch, f.name) for f in dataclasses.fields(batch)}


def test_compact_batches_convert_to_the_same_values(reference: Path) -> None:
    full, compact = WindowDataset(reference), WindowDataset(reference, compact=True)
    items = list(range(len(full)))
    a, b = full.__getitems__(items), compact.__getitems__(items)
    for name, t in _fields(b).items():
        assert t.dtype == COMPACT_DTYPES[name], name
    assert b.nbytes < 0.5 * a.nbytes
    converted = b.to("cpu")
    for name, t in _fields(converted).items():
        assert t.dtype == BATCH_DTYPES[name] == _fields(a)[name].dtype, name
        assert torch.equal(t, _fields(a)[name]), name
    assert int(a.instance.max()) > 0  # the store has vehicles: the ids were compared
    # a float32 batch goes through .to unchanged
    for name, t in _fields(a.to("cpu")).items():
        assert torch.equal(t, _fields(a)[name]), name


def test_a_workers_compact_batch_arrives_whole(reference: Path) -> None:
    ds = WindowDataset(reference, compact=True)
    loader = torch.utils.data.DataLoader(
        ds, batch_size=2, num_workers=1, collate_fn=collate_windows
    )
    got = [b.to("cpu") for b in loader]
    want = WindowDataset(reference).__getitems__(list(range(len(ds))))
    assert torch.equal(torch.cat([b.inputs for b in got]), want.inputs)
    assert torch.equal(torch.cat([b.instance for b in got]), want.instance)


def test_instance_ids_beyond_the_slots_are_refused(reference: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy.zarr"
    shutil.copytree(reference, copy)
    arr = zarr.open_array(str(copy / "windows" / "instance"), mode="r+")
    window = np.asarray(arr[0])
    window[0, 0, 0] = 300
    arr[0] = window
    WindowDataset(copy).__getitems__([0])  # int64 batches hold any id
    with pytest.raises(StoreError, match=r"window 0 .*holds ids 0\.\.300"):
        WindowDataset(copy, compact=True).__getitems__([0])


def test_training_on_compact_batches_is_the_same_run(reference: Path, tmp_path: Path) -> None:
    torch.set_num_threads(1)
    run = preset("tiny").with_batch_size(2)
    cfg = TrainConfig(steps=3, seed=1, tensorboard=False)
    results = []
    for compact in (False, True):
        ds = WindowDataset(reference, channels=run.model.input_channels, compact=compact)
        results.append(train(ds, run, tmp_path / str(compact), cfg, collate_fn=collate_windows))
    assert results[0].losses == results[1].losses and len(results[0].losses) == 3
    for (k, p), q in zip(
        results[0].model.state_dict().items(), results[1].model.state_dict().values(), strict=True
    ):
        assert torch.equal(p, q), k
