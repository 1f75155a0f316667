"""Training the camera model: a :class:`~predictor.engine.loop.TrainTask` run by the shared engine
(atomic checkpoints, exact resume, NaN guard, TensorBoard, bf16 autocast and DDP on GPU),
then a validation pass whose IoU the run directory keeps (``validation.json``)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from dogm_pipeline.semantics.camera.config import CameraRunConfig
from dogm_pipeline.semantics.camera.data import CameraBatch, CameraKeyframes, collate_keyframes
from dogm_pipeline.semantics.camera.metrics import IouCounter
from dogm_pipeline.semantics.camera.network import LiftSplatShoot
from dogm_pipeline.semantics.camera.runs import TRAIN_HINT, VALIDATION_NAME
from dogm_pipeline.sensors import NuScenesReader
from predictor.engine import TrainConfig, TrainResult, fit
from predictor.engine.checkpoint import atomic_write_text
from predictor.engine.tensorboard import RunWriter

#: Columns between the predicted and the true BEV of a TensorBoard panel.
_PANEL_GAP_PX = 2


@dataclass(frozen=True)
class CameraLoss:
    """BCE with logits and LSS's positive weight; the batch IoU for the logs."""

    total: torch.Tensor
    iou: float

    def scalars(self) -> dict[str, float]:
        return {"bce": float(self.total.detach()), "batch_iou": self.iou}


def bev_panel(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(3, cells, 2 cells + gap) float32 RGB: the predicted probability (grey) beside the
    target (white), rows back and columns right as on the grid."""
    prob = torch.sigmoid(logits.detach().float()).cpu()
    true = target.detach().float().cpu()
    gap = torch.zeros(prob.shape[0], _PANEL_GAP_PX)
    return torch.cat([prob, gap, true], dim=1)[None].repeat(3, 1, 1).clamp(0.0, 1.0)


@dataclass(frozen=True)
class CameraTask:
    """The camera model's network, loss and logging for :func:`predictor.engine.loop.fit`."""

    run: CameraRunConfig
    sample_name: str = "keyframes"

    @property
    def batch_size(self) -> int:
        return self.run.optim.batch_size

    @property
    def grad_clip_norm(self) -> float | None:
        return self.run.optim.grad_clip_norm

    def config_json(self) -> str:
        return self.run.to_json()

    def resume_mismatch(self, saved_config_json: str) -> str | None:
        saved = CameraRunConfig.from_json(saved_config_json)
        if saved == self.run:
            return None
        return (
            f"preset {saved.preset!r}, batch {saved.optim.batch_size}; resume with the same "
            "preset and batch size, or train into a new --out"
        )

    def build_model(self) -> nn.Module:
        return LiftSplatShoot(self.run.model, self.run.backbone_weights)

    def build_optimizer(self, model: nn.Module) -> torch.optim.Optimizer:
        return torch.optim.Adam(
            model.parameters(),
            lr=self.run.optim.learning_rate,
            weight_decay=self.run.optim.weight_decay,
        )

    def to_device(self, batch: CameraBatch, device: torch.device) -> CameraBatch:
        return batch.to(device)

    def count(self, batch: CameraBatch) -> int:
        return int(batch.images.shape[0])

    def describe(self, batch: CameraBatch) -> str:
        return f"keyframes {batch.index.tolist()} of the dataset"

    def forward(self, model: nn.Module, batch: CameraBatch) -> torch.Tensor:
        return model(*batch.geometry())

    def loss(self, output: torch.Tensor, batch: CameraBatch) -> CameraLoss:
        pos_weight = torch.tensor(self.run.optim.pos_weight, device=output.device)
        bce = F.binary_cross_entropy_with_logits(
            output.float(), batch.target, pos_weight=pos_weight
        )
        return CameraLoss(total=bce, iou=IouCounter.batch_iou(output, batch.target))

    def log_scalars(
        self, writer: RunWriter, step: int, terms: CameraLoss, output: torch.Tensor
    ) -> None:
        return None

    def log_images(
        self,
        writer: RunWriter,
        step: int,
        model: nn.Module,
        batch: CameraBatch,
        output: torch.Tensor,
    ) -> None:
        for i in range(min(2, output.shape[0])):
            writer.image(f"bev/{i}", bev_panel(output[i, 0], batch.target[i, 0]), step)
            first = batch.images[i, 0].detach().float().cpu()
            writer.image(
                f"camera/{i}", (first - first.min()) / (first.max() - first.min() + 1e-6), step
            )


def train_camera(
    reader: NuScenesReader,
    run: CameraRunConfig,
    out_dir: Path,
    config: TrainConfig,
    *,
    split: str | None = "train",
    val_split: str | None = "val",
    max_keyframes: int | None = None,
    on_step: Callable[[int, int, CameraLoss], None] | None = None,
) -> tuple[TrainResult[CameraLoss], dict[str, Any] | None]:
    """Train on the keyframes of ``split`` (None: all), then evaluate on ``val_split``
    (``all``: every scene; None: skip) and write ``validation.json`` into the run directory.

    Returns:
        The engine's result and the validation report (None when skipped or empty).
    """
    from dogm_pipeline.semantics.camera.evaluation import EvalConfig, evaluate_camera

    dataset = CameraKeyframes(
        reader,
        run,
        splits=None if split is None else [split],
        augment=True,
        max_keyframes=max_keyframes,
    )
    result = fit(
        CameraTask(run),
        dataset,
        out_dir,
        config,
        collate_fn=collate_keyframes,
        on_step=on_step,
        train_hint=TRAIN_HINT,
    )
    report = None
    if val_split is not None and result.model is not None:
        val = CameraKeyframes(reader, run, splits=None if val_split == "all" else [val_split])
        if len(val):
            report = evaluate_camera(
                result.model, run, val, EvalConfig(device=config.device), split=val_split
            )
            report = {**report, "steps": result.steps}
            atomic_write_text(json.dumps(report, indent=2) + "\n", Path(out_dir) / VALIDATION_NAME)
    return result, report


def train_on_dataroot(
    dataroot: Path,
    version: str,
    run: CameraRunConfig,
    out_dir: Path,
    config: TrainConfig,
    *,
    split: str | None = "train",
    val_split: str | None = "val",
    max_keyframes: int | None = None,
    on_step: Callable[[int, int, CameraLoss], None] | None = None,
) -> tuple[TrainResult[CameraLoss], dict[str, Any] | None]:
    """:func:`train_camera` on a dataroot (read through the devkit)."""
    return train_camera(
        NuScenesReader(dataroot, version),
        run,
        out_dir,
        config,
        split=split,
        val_split=val_split,
        max_keyframes=max_keyframes,
        on_step=on_step,
    )
