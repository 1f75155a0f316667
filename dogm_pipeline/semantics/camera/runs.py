"""Camera run directories: the engine's checkpoint holding a :class:`CameraRunConfig`, the
validation report ``validation.json``, and what a store records of the model it used."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from torch import nn

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.semantics import SemanticsModelRecord
from dogm_pipeline.semantics.camera.config import CameraRunConfig
from dogm_pipeline.semantics.camera.network import LiftSplatShoot
from predictor.engine.checkpoint import checkpoint_path, file_sha256, load_checkpoint
from predictor.engine.errors import CheckpointError

VALIDATION_NAME = "validation.json"
#: What a missing camera checkpoint tells the user to do.
TRAIN_HINT = "train it first (dogm lss train DATAROOT --version V --out RUN)"


def load_camera_run(run_dir: Path) -> tuple[CameraRunConfig, nn.Module, dict[str, Any]]:
    """The config, the trained network (CPU, eval mode) and the checkpoint of a camera run.

    Raises:
        CheckpointError: no or bad checkpoint, or weights that do not fit the config.
    """
    path = checkpoint_path(run_dir)
    state = load_checkpoint(path, train_hint=TRAIN_HINT)
    try:
        run = CameraRunConfig.from_json(state["config"])
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(
            f"{path} holds no camera model config ({exc}); is it a predictor run?"
        ) from exc
    model = LiftSplatShoot(run.model)
    try:
        model.load_state_dict(state["model"])
    except RuntimeError as exc:
        raise CheckpointError(f"weights in {path} do not fit preset {run.preset!r}: {exc}") from exc
    model.eval()
    return run, model, state


def validation_report(run_dir: Path) -> dict[str, Any] | None:
    """The run's ``validation.json`` (written at the end of training), or None."""
    path = Path(run_dir) / VALIDATION_NAME
    if not path.is_file():
        return None
    try:
        return dict(json.loads(path.read_text()))
    except (json.JSONDecodeError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path} is not valid JSON ({exc}); rerun dogm lss evaluate") from None


def model_record(run_dir: Path) -> SemanticsModelRecord:
    """What a store records of a camera run: its path, checkpoint hash, preset, steps and
    validation IoU (None when the run was never validated).

    Raises:
        CheckpointError: no or bad checkpoint.
    """
    run_dir = Path(run_dir).expanduser().resolve()
    path = checkpoint_path(run_dir)
    state = load_checkpoint(path, train_hint=TRAIN_HINT)
    try:
        run = CameraRunConfig.from_json(state["config"])
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{path} holds no camera model config ({exc})") from exc
    report = validation_report(run_dir)
    return SemanticsModelRecord(
        run_dir=str(run_dir),
        checkpoint_sha256=file_sha256(path),
        preset=run.preset,
        steps=int(state["step"]),
        val_iou=None if report is None else report.get("iou"),
        val_split="" if report is None else str(report.get("split", "")),
    )
