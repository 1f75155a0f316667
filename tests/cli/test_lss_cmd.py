"""dogm lss train / evaluate, dogm bench lss, and dogm preprocess --semantics lss end to end
on a small synthetic world (the store validates and records the model)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import zarr
from typer.testing import CliRunner

from cli.app import app
from data_schemas import v1
from dogm_pipeline.synthetic import VERSION as SYNTH_VERSION
from predictor.engine import file_sha256
from tests.fixtures.worlds import small_config_file, synthetic_world

torch.set_num_threads(1)
runner = CliRunner()


def _invoke(*args: object) -> str:
    result = runner.invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result.output


def test_train_evaluate_and_preprocess_with_the_camera_model(
    tmp_path: Path, tmp_path_factory: pytest.TempPathFactory
) -> None:
    world = synthetic_world("one-scene-4s", tmp_path_factory).dataroot
    run = tmp_path / "run"
    common = ("--version", SYNTH_VERSION, "--device", "cpu")
    out = _invoke(
        "lss",
        "train",
        world,
        *common,
        "--out",
        run,
        "--steps",
        2,
        "--batch-size",
        1,
        "--split",
        "all",
        "--val-split",
        "all",
        "--no-tensorboard",
    )
    assert "trained tiny to step 2" in out and "vehicle IoU" in out
    validation = json.loads((run / "validation.json").read_text())
    assert validation["split"] == "all" and validation["steps"] == 2
    assert set(validation["bands"]) == {"0-20 m", "20-35 m", "35-50 m"}
    # a resumed run continues at its step (here with a DataLoader worker)
    assert "to step 3" in _invoke(
        "lss",
        "train",
        world,
        *common,
        "--out",
        run,
        "--steps",
        3,
        "--batch-size",
        1,
        "--split",
        "all",
        "--val-split",
        "none",
        "--resume",
        "--workers",
        1,
        "--no-tensorboard",
    )

    def evaluate(*extra: object) -> dict:
        args = (run, world, *common, "--split", "all", "--max-keyframes", 2, *extra, "--json")
        return json.loads(_invoke("lss", "evaluate", *args))

    report = evaluate("--pictures", 1)
    assert report["keyframes"] == 2 and report["steps"] == 3 and report["preset"] == "tiny"
    assert 0 <= report["intersection"] <= report["union"]
    assert len(report["pictures"]) == 1 and Path(report["pictures"][0]).is_file()
    assert "LSS convention" in report["visibility"]
    fiery = evaluate("--pictures", 0, "--min-visibility", 2)
    assert "FIERY" in fiery["visibility"] and fiery["eval_config"]["min_visibility"] == 2
    assert fiery["union"] <= report["union"]  # fewer target cells, the same predictions

    store = tmp_path / "lss.zarr"
    config = small_config_file(tmp_path)
    no_model = runner.invoke(
        app,
        [
            "preprocess",
            str(world),
            "--version",
            SYNTH_VERSION,
            "--out",
            str(store),
            "--config",
            str(config),
            "--semantics",
            "lss",
        ],
    )
    assert no_model.exit_code == 1 and "needs a trained camera model" in " ".join(
        no_model.output.split()
    )
    _invoke(
        "preprocess",
        world,
        "--version",
        SYNTH_VERSION,
        "--out",
        store,
        "--config",
        config,
        "--semantics",
        "lss",
        "--semantics-model",
        run,
    )
    assert "semantics: lss (camera model)" in " ".join(_invoke("validate", store).split())
    attrs = v1.open_store(store).attributes
    record = attrs.semantics_model
    assert attrs.semantics == "lss" and record is not None
    assert record["checkpoint_sha256"] == file_sha256(run / "checkpoint.pt")
    assert record["preset"] == "tiny" and record["steps"] == 3
    assert record["val_iou"] == validation["iou"] and record["val_split"] == "all"
    inputs = np.asarray(zarr.open_group(str(store / "windows"), mode="r")["inputs"][:])
    sem = inputs[:, :, v1.INPUT_CHANNELS.index("semantics")].astype(np.float32)
    assert 0.0 <= sem.min() and sem.max() <= 1.0 and sem.std() > 0


def test_bench_lss_prints_both_splats_and_the_data_pipeline(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    world = synthetic_world("one-scene-4s", tmp_path_factory).dataroot
    args = ("bench", "lss", "--preset", "tiny", "--steps", 1, "--keyframes", 1)
    args += ("--batch-size", 1, "--device", "cpu")
    out = json.loads(_invoke(*args, "--json"))
    (r,) = out
    assert r["preset"] == "tiny" and r["train_keyframes_per_s"] > 0
    assert r["inference_ms_per_keyframe"] > 0 and r["splat"]["index_add_ms"] > 0
    assert r["data"] is None
    text = " ".join(_invoke(*args, "--dataroot", world, "--version", SYNTH_VERSION).split())
    assert "data pipeline (8 keyframes of" in text and "keep the training step fed" in text
    no_version = runner.invoke(app, [str(a) for a in (*args, "--dataroot", world)])
    assert no_version.exit_code != 0 and "--version" in no_version.output
