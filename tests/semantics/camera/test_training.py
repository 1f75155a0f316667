"""The tiny camera model overfits a handful of keyframes (IoU > 0.8), trained by the shared
engine."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from dogm_pipeline.semantics.camera.data import CameraKeyframes, collate_keyframes
from dogm_pipeline.semantics.camera.evaluation import EvalConfig, evaluate_camera
from dogm_pipeline.semantics.camera.presets import camera_preset
from dogm_pipeline.semantics.camera.training import CameraTask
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
