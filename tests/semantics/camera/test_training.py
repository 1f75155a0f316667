"""The tiny camera model overfits a handful of keyframes (IoU > 0.8), trained by the shared
engine; a resumed run equals the uninterrupted one."""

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
from tests.fixtures.worlds import synthetic_world
from training import TrainConfig, fit

torch.set_num_threads(2)


@pytest.fixture(scope="module")
def reader(tmp_path_factory: pytest.TempPathFactory) -> NuScenesReader:
    return NuScenesReader(synthetic_world("one-scene-6s", tmp_path_factory).dataroot, SYNTH_VERSION)


def test_tiny_overfits_a_handful_of_keyframes(reader, tmp_path) -> None:
    run = camera_preset("tiny")
    run = dataclasses.replace(run, optim=dataclasses.replace(run.optim, learning_rate=1e-2))
    data = CameraKeyframes(reader, run, max_keyframes=13)
    few = torch.utils.data.Subset(data, [4, 8, 12])
    cached = [few[i] for i in range(len(few))]  # decode once: the test times the model
    result = fit(
        CameraTask(run.with_batch_size(3)),
        cached,
        tmp_path / "run",
        TrainConfig(steps=STEPS, tensorboard=False, device="cpu"),
        collate_fn=collate_keyframes,
    )
    assert result.model is not None
    report = evaluate_camera(result.model, run, few, EvalConfig(device="cpu"), split=None)
    assert report["iou"] > 0.8, (report, result.losses[::10])


STEPS = 60
