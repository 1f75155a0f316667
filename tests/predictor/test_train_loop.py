"""Training: exact resume, determinism, NaN guard, checkpoints, TensorBoard."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from predictor.checkpoint import checkpoint_path, load_checkpoint, load_run
from predictor.config import preset
from predictor.errors import CheckpointError, ConfigError, TrainingDivergedError
from predictor.synthetic import SyntheticWindowConfig, SyntheticWindows
from predictor.train import DEFAULT_TRAIN_STEPS, TrainConfig, epoch_batches, train

torch.set_num_threads(1)

SMALL = SyntheticWindowConfig(
    grid_cells=32, vehicle_length_cells=(5, 8), vehicle_width_cells=(3, 4)
)


@pytest.fixture(scope="module")
def dataset():
    return SyntheticWindows(5, seed=11, config=SMALL)


@pytest.fixture(scope="module")
def run():
    return preset("tiny").with_batch_size(2)


def _params(run_dir):
    _, model, state = load_run(run_dir)
    return model.state_dict(), state


def test_resume_equals_uninterrupted(tmp_path, dataset, run):
    # 5 windows, batch 2 -> 3 steps per epoch: the interruption falls mid-epoch.
    full = train(dataset, run, tmp_path / "full", TrainConfig(steps=7, seed=3, tensorboard=False))
    part = train(
        dataset,
        run,
        tmp_path / "part",
        TrainConfig(steps=4, seed=3, tensorboard=False, checkpoint_every=2),
    )
    assert part.steps == 4
    rest = train(
        dataset,
        run,
        tmp_path / "part",
        TrainConfig(steps=7, seed=3, resume=True, tensorboard=False),
    )
    assert rest.steps == 7 and len(rest.losses) == 3
    assert full.losses[4:] == rest.losses  # bitwise: floats compare equal
    a, sa = _params(tmp_path / "full")
    b, sb = _params(tmp_path / "part")
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert (sa["step"], sa["epoch"], sa["batch_in_epoch"]) == (
        sb["step"],
        sb["epoch"],
        sb["batch_in_epoch"],
    )
    assert torch.equal(sa["rng_cpu"], sb["rng_cpu"])


def test_same_seed_same_run_other_seed_other_run(tmp_path, dataset, run):
    a = train(dataset, run, tmp_path / "a", TrainConfig(steps=2, seed=5, tensorboard=False))
    b = train(dataset, run, tmp_path / "b", TrainConfig(steps=2, seed=5, tensorboard=False))
    c = train(dataset, run, tmp_path / "c", TrainConfig(steps=2, seed=6, tensorboard=False))
    assert a.losses == b.losses
    assert a.losses != c.losses


def test_checkpoint_contents_and_tensorboard(tmp_path, dataset, run):
    out = tmp_path / "run"
    train(dataset, run, out, TrainConfig(epochs=1, seed=0, log_every=1, image_every=1))
    state = load_checkpoint(checkpoint_path(out))  # weights_only=True inside
    assert state["step"] == 3 and state["epoch"] == 1 and state["batch_in_epoch"] == 0
    assert state["dataset_len"] == 5
    assert "state" in state["optimizer"] and state["optimizer"]["param_groups"][0]["lr"] == 2e-3
    assert (out / "run.json").is_file()
    events = list((out / "tensorboard").glob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 0
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(out / "tensorboard"), size_guidance={"images": 0, "scalars": 0})
    acc.Reload()
    tags = acc.Tags()
    for name in ("present_bce", "future_bce", "warped_bce", "flow_l1", "kl", "total"):
        assert f"loss/{name}" in tags["scalars"]
    assert "kl_per_dim/00" in tags["scalars"] and "sigma/present_mean" in tags["scalars"]
    assert "grids/0" in tags["images"]
    # No temporary files are left behind by the atomic writes.
    assert not [p for p in out.iterdir() if ".tmp" in p.name]


def test_fresh_run_refuses_an_existing_run_and_resume_checks_config(tmp_path, dataset, run):
    out = tmp_path / "run"
    train(dataset, run, out, TrainConfig(steps=1, tensorboard=False))
    with pytest.raises(CheckpointError, match="--resume"):
        train(dataset, run, out, TrainConfig(steps=2, tensorboard=False))
    other = preset("tiny-sem-vel").with_batch_size(2)
    with pytest.raises(CheckpointError, match="another config"):
        train(dataset, other, out, TrainConfig(steps=2, resume=True, tensorboard=False))
    with pytest.raises(CheckpointError, match="seed"):
        train(dataset, run, out, TrainConfig(steps=2, seed=9, resume=True, tensorboard=False))
    with pytest.raises(CheckpointError, match="no checkpoint"):
        train(dataset, run, tmp_path / "none", TrainConfig(steps=2, resume=True, tensorboard=False))


class _Poisoned(torch.utils.data.Dataset):
    def __init__(self, base):
        self.base = base

    def __len__(self):
        return len(self.base)

    def __getitem__(self, i):
        sample = dict(self.base[i])
        sample["inputs"] = sample["inputs"].clone()
        sample["inputs"][0, 0, 0, 0] = float("nan")
        return sample


def test_nan_guard(tmp_path, dataset, run):
    with pytest.raises(TrainingDivergedError, match="not finite at step 1"):
        train(_Poisoned(dataset), run, tmp_path / "nan", TrainConfig(steps=2, tensorboard=False))


def test_epoch_batches_cover_every_window_once_per_epoch():
    for world in (1, 2, 3):
        seen = []
        for rank in range(world):
            batches = epoch_batches(10, 3, seed=1, epoch=2, rank=rank, world_size=world)
            seen += [i for b in batches for i in b]
        assert set(seen) == set(range(10))
        assert len(seen) == world * -(-10 // world)
    assert epoch_batches(10, 3, 1, 0) != epoch_batches(10, 3, 1, 1)
    assert epoch_batches(10, 3, 1, 0) == epoch_batches(10, 3, 1, 0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"steps": 1, "epochs": 1}, "one of steps and epochs"),
        ({"steps": 0}, "steps"),
        ({"steps": 1, "checkpoint_every": 0}, "checkpoint_every"),
        ({"steps": 1, "device": "tpu"}, "device"),
    ],
)
def test_train_config_validation(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        TrainConfig(**kwargs)


def test_train_config_defaults_to_a_step_budget():
    assert TrainConfig().steps == DEFAULT_TRAIN_STEPS and TrainConfig().epochs is None
    assert TrainConfig(epochs=2).steps is None


def test_predrnn_trains(tmp_path, dataset):
    run = dataclasses.replace(preset("predrnn-tiny")).with_batch_size(2)
    result = train(dataset, run, tmp_path / "p", TrainConfig(steps=2, tensorboard=False))
    assert result.steps == 2 and all(map(lambda v: v == v, result.losses))
