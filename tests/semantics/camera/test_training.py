"""The tiny camera model overfits a handful of keyframes (IoU > 0.8), trained by the shared
engine."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from dogm_pipeline.semantics.camera.data import CameraKeyframes, collate_keyframes
from dogm_pipeline.semantics.camera.evaluation import EvalConfig, evaluate_camera
from dogm_pipeline.semantics.camera.presets import camera_preset
from dogm_pipeline.semantics.camera.training import (
    CameraOutput,
    CameraTask,
    soft_dice_loss,
)
from dogm_pipeline.sensors import NuScenesReader
from dogm_pipeline.synthetic import VERSION as SYNTH_VERSION
from predictor.engine import TrainConfig, fit
from tests.fixtures.worlds import synthetic_world

#: Steps to overfit two keyframes at learning rate 1e-2 (IoU ~0.85 after 100, ~0.95 after 160).
STEPS = 150


@pytest.fixture(autouse=True)
def _one_thread():
    # one thread: on a loaded two-core machine a second one mostly waits
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_tiny_overfits_a_handful_of_keyframes(tmp_path, tmp_path_factory) -> None:
    world = synthetic_world("one-scene-6s", tmp_path_factory)
    run = camera_preset("tiny")
    run = dataclasses.replace(run, optim=dataclasses.replace(run.optim, learning_rate=1e-2))
    data = CameraKeyframes(NuScenesReader(world.dataroot, SYNTH_VERSION), run, max_keyframes=9)
    few = torch.utils.data.Subset(data, [4, 8])
    cached = [few[i] for i in range(len(few))]  # decode once: the test trains the model
    result = fit(
        CameraTask(run.with_batch_size(2)),
        cached,
        tmp_path / "run",
        TrainConfig(steps=STEPS, tensorboard=False, device="cpu"),
        collate_fn=collate_keyframes,
    )
    assert result.model is not None and result.steps == STEPS
    report = evaluate_camera(result.model, run, few, EvalConfig(device="cpu"), split=None)  # type: ignore[arg-type]
    assert report["keyframes"] == 2 and report["union"] > 0
    assert report["iou"] > 0.8, (report["iou"], result.losses[::10])


def test_resume_with_loader_workers_is_exact(tmp_path, tmp_path_factory) -> None:
    """The augmentation comes from (seed, epoch, index) alone: 4 steps in process and 2 + 2
    steps with a DataLoader worker, resumed, give the same weights bit for bit."""
    world = synthetic_world("one-scene-4s", tmp_path_factory)
    run = camera_preset("tiny").with_batch_size(2)
    reader = NuScenesReader(world.dataroot, SYNTH_VERSION)

    def train(out: str, steps: int, workers: int, resume: bool = False) -> dict[str, torch.Tensor]:
        data = CameraKeyframes(reader, run, max_keyframes=5, augment=True, seed=3)
        config = TrainConfig(
            steps=steps, seed=3, workers=workers, resume=resume, tensorboard=False, device="cpu"
        )
        result = fit(
            CameraTask(run, total_steps=4),
            data,
            tmp_path / out,
            config,
            collate_fn=collate_keyframes,
        )
        assert result.model is not None
        return result.model.state_dict()

    straight = train("a", 4, workers=0)  # 5 keyframes, batch 2: the run crosses an epoch
    train("b", 2, workers=1)
    resumed = train("b", 4, workers=1, resume=True)
    assert straight.keys() == resumed.keys()
    for name, value in straight.items():
        assert torch.equal(value, resumed[name]), name


def test_augmentation_is_drawn_per_seed_epoch_and_index(tmp_path_factory) -> None:
    world = synthetic_world("one-scene-4s", tmp_path_factory)
    reader = NuScenesReader(world.dataroot, SYNTH_VERSION)
    run = camera_preset("tiny")
    a = CameraKeyframes(reader, run, max_keyframes=2, augment=True, seed=1)
    b = CameraKeyframes(reader, run, max_keyframes=2, augment=True, seed=1)
    first = a[1]["input_from_image"]
    assert np.array_equal(first, b[1]["input_from_image"])  # another instance, same draw
    a.set_epoch(1)
    assert not np.array_equal(first, a[1]["input_from_image"])  # another epoch, another draw
    assert not np.array_equal(first, b[0]["input_from_image"])


def test_soft_dice_loss_and_its_weight_in_the_camera_loss() -> None:
    target = torch.zeros(2, 1, 8, 8)
    target[:, :, 2:5, 3:6] = 1.0
    right = torch.where(target > 0, 20.0, -20.0)
    assert float(soft_dice_loss(right, target)) < 1e-6  # the targets themselves
    assert float(soft_dice_loss(-right, target)) > 0.97  # everything wrong
    assert float(soft_dice_loss(torch.full_like(target, -30.0), torch.zeros_like(target))) == 0
    logits = torch.randn(2, 1, 8, 8, generator=torch.Generator().manual_seed(0))
    batch = dataclasses.make_dataclass("B", ["target", "depth"])(target, None)
    run = camera_preset("tiny")
    assert run.optim.dice_weight == 1.0 and camera_preset("lss").optim.dice_weight == 0.0
    run = dataclasses.replace(run, optim=dataclasses.replace(run.optim, dice_weight=0.0))
    plain = CameraTask(run=run).loss(CameraOutput(logits), batch)
    weighted = dataclasses.replace(run, optim=dataclasses.replace(run.optim, dice_weight=0.5))
    terms = CameraTask(run=weighted).loss(CameraOutput(logits), batch)
    assert plain.dice is None and "dice" not in plain.scalars()
    torch.testing.assert_close(terms.total, plain.total + 0.5 * soft_dice_loss(logits, target))
    assert terms.scalars()["dice"] == pytest.approx(float(soft_dice_loss(logits, target)))


def test_a_resume_with_other_options_names_what_differs() -> None:
    run = camera_preset("tiny")
    task = CameraTask(run=run)
    assert task.resume_mismatch(run.to_json()) is None
    old = dataclasses.replace(run, optim=dataclasses.replace(run.optim, dice_weight=0.0))
    message = task.resume_mismatch(old.to_json())
    assert message is not None
    assert "optim.dice_weight 0.0 in the checkpoint, 1.0 now" in message and "new --out" in message
    fiery = dataclasses.replace(old, min_visibility=2)
    assert "min_visibility 2 in the checkpoint, 1 now" in str(task.resume_mismatch(fiery.to_json()))
