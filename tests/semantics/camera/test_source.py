"""The lss source: one BEV per keyframe (batched, no grad), moved into each window's frame
with the allo-centric resampler; the store records the model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import dogm_pipeline.semantics.camera.source as source_module
from dogm_pipeline.allocentric import resample_probability
from dogm_pipeline.geometry import OUTPUT_GRID
from dogm_pipeline.ground_truth import ego_flat_pose
from dogm_pipeline.semantics import SemanticsContext, make_semantics_source
from dogm_pipeline.semantics.camera.presets import camera_preset
from dogm_pipeline.semantics.camera.runs import model_record
from dogm_pipeline.semantics.camera.training import CameraTask
from dogm_pipeline.sensors import NuScenesReader
from dogm_pipeline.synthetic import VERSION as SYNTH_VERSION
from predictor.engine import CHECKPOINT_FORMAT_VERSION, checkpoint_path, save_checkpoint
from tests.fixtures.worlds import synthetic_world

torch.set_num_threads(1)


def write_untrained_run(run_dir: Path) -> None:
    """A camera run directory holding the tiny preset's initial weights (no training)."""
    run = camera_preset("tiny")
    task = CameraTask(run)
    torch.manual_seed(0)
    model = task.build_model()
    save_checkpoint(
        checkpoint_path(run_dir),
        {
            "format_version": CHECKPOINT_FORMAT_VERSION,
            "config": run.to_json(),
            "model": model.state_dict(),
            "optimizer": task.build_optimizer(model).state_dict(),
            "step": 0,
            "epoch": 0,
            "batch_in_epoch": 0,
            "dataset_len": 1,
            "seed": 0,
            "rng_cpu": torch.get_rng_state(),
            "rng_cuda": [],
        },
    )


def test_one_bev_per_keyframe_resampled_into_each_window(
    tmp_path: Path, tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    world = synthetic_world("one-scene-4s", tmp_path_factory)
    write_untrained_run(tmp_path / "run")
    record = model_record(tmp_path / "run")
    assert record.preset == "tiny" and record.steps == 0 and record.val_iou is None
    inferred: list[int] = []
    predict = source_module.predict_keyframes

    def counting(model, run, reader, keyframes, **kwargs):  # type: ignore[no-untyped-def]
        inferred.extend(k.timestamp_us for k in keyframes)
        return predict(model, run, reader, keyframes, **kwargs)

    monkeypatch.setattr(source_module, "predict_keyframes", counting)
    ctx = SemanticsContext(
        dataroot=world.dataroot, version=SYNTH_VERSION, model=record, batch_size=3
    )
    lss = make_semantics_source("lss", ctx)
    reader = NuScenesReader(world.dataroot, SYNTH_VERSION)
    scene = reader.scene(world.scene_names[0], lidar_rate="keyframes")
    # the inputs of windows 0..2: keyframes 0-2, 1-3, 2-4, each seen from the window's present
    grids = {}
    for w in range(3):
        present = ego_flat_pose(scene.keyframes[w + 2])
        for k in range(w, w + 3):
            grids[w, k] = lss(scene, k, OUTPUT_GRID, present)
    assert len(inferred) == len(set(inferred))  # never twice
    assert len(inferred) <= 5 + 2  # keyframes 0..4, and at most a batch's look-ahead
    bev = lss.keyframe_bev(scene, 1)  # type: ignore[attr-defined]
    run = camera_preset("tiny")
    assert bev.shape == run.model.bev.grid.shape and 0 <= bev.min() and bev.max() <= 1
    want = resample_probability(
        bev,
        run.model.bev.grid,
        ego_flat_pose(scene.keyframes[1]),
        OUTPUT_GRID,
        ego_flat_pose(scene.keyframes[3]),
        samples_per_side=source_module.RESAMPLE_SAMPLES_PER_SIDE,
    )
    np.testing.assert_array_equal(grids[1, 1], want)
    assert grids[1, 1].shape == OUTPUT_GRID.shape and grids[1, 1].dtype == np.float32
    # a model file that changed under the store is refused
    (tmp_path / "run" / "checkpoint.pt").write_bytes(b"changed")
    source_module._MODELS.clear()
    with pytest.raises(Exception, match="not the one the store records"):
        make_semantics_source("lss", ctx)


def test_the_source_needs_a_model() -> None:
    with pytest.raises(Exception, match="needs a trained camera model"):
        make_semantics_source("lss", SemanticsContext())
