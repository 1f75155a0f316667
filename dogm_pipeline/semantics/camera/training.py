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
from dogm_pipeline.semantics.camera.depth_target import NO_DEPTH
from dogm_pipeline.semantics.camera.metrics import IouCounter
from dogm_pipeline.semantics.camera.network import LiftSplatShoot
from dogm_pipeline.semantics.camera.optim import ScheduledAdam
from dogm_pipeline.semantics.camera.runs import TRAIN_HINT, VALIDATION_NAME
from dogm_pipeline.sensors import NuScenesReader
from predictor.engine import TrainConfig, TrainResult, fit
from predictor.engine.checkpoint import atomic_write_text
from predictor.engine.distributed import init_distributed
from predictor.engine.run_task import RunConfigTask
from predictor.engine.schedule import epoch_batches
from predictor.engine.tensorboard import RunWriter

#: Columns between the predicted and the true BEV of a TensorBoard panel.
_PANEL_GAP_PX = 2


@dataclass(frozen=True)
class CameraOutput:
    """What the network returns in training: (B, 1, cells, cells) vehicle logits and, when
    the depth loss is on, the lift's (B, N, D, fH, fW) depth probabilities."""

    logits: torch.Tensor
    depth: torch.Tensor | None = None


@dataclass(frozen=True)
class CameraLoss:
    """BCE with logits and LSS's positive weight, plus ``depth_weight`` times the depth cross
    entropy and ``dice_weight`` times the soft-Dice loss when those are on; the batch IoU
    for the logs."""

    total: torch.Tensor
    bce: torch.Tensor
    depth: torch.Tensor | None
    iou: float
    dice: torch.Tensor | None = None

    def scalars(self) -> dict[str, float]:
        out = {"bce": float(self.bce.detach()), "batch_iou": self.iou}
        if self.depth is not None:
            out["depth_ce"] = float(self.depth.detach())
        if self.dice is not None:
            out["dice"] = float(self.dice.detach())
        return out


def soft_dice_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """1 - the soft Dice coefficient of sigmoid(``logits``) and the {0, 1} ``target``, summed
    over the whole batch (smoothed by 1, so an empty target and prediction score 0)."""
    p = torch.sigmoid(logits.float())
    t = target.float()
    return 1.0 - (2.0 * (p * t).sum() + 1.0) / (p.sum() + t.sum() + 1.0)


def depth_cross_entropy(depth: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean negative log-probability of the target bin over the feature pixels that have one.

    Args:
        depth: (B, N, D, fH, fW) depth probabilities.
        target: (B, N, fH, fW) int64 bins, ``NO_DEPTH`` where none.

    Returns:
        Scalar float32 (0 when no pixel has a target).
    """
    logp = torch.log(depth.float().clamp_min(1e-6)).flatten(0, 1)
    flat = target.flatten(0, 1)
    if not bool((flat != NO_DEPTH).any()):
        return logp.sum() * 0.0
    return F.nll_loss(logp, flat, ignore_index=NO_DEPTH)


def bev_panel(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(3, cells, 2 cells + gap) float32 RGB: the predicted probability (grey) beside the
    target (white), rows back and columns right as on the grid."""
    prob = torch.sigmoid(logits.detach().float()).cpu()
    true = target.detach().float().cpu()
    gap = torch.zeros(prob.shape[0], _PANEL_GAP_PX)
    return torch.cat([prob, gap, true], dim=1)[None].repeat(3, 1, 1).clamp(0.0, 1.0)


@dataclass(frozen=True)
class CameraTask(RunConfigTask):
    """The camera model's network, loss and logging for :func:`predictor.engine.loop.fit`.

    Attributes:
        run: the camera run.
        total_steps: the run's optimiser steps in total, the horizon of a decaying learning
            rate schedule (None: the schedule does not decay).
    """

    run: CameraRunConfig
    sample_name: str = "keyframes"
    total_steps: int | None = None

    def build_model(self) -> nn.Module:
        return LiftSplatShoot(self.run.model, self.run.backbone_weights)

    def build_optimizer(self, model: nn.Module) -> torch.optim.Optimizer:
        return ScheduledAdam(model.parameters(), self.run.optim, self.total_steps)

    def to_device(self, batch: CameraBatch, device: torch.device) -> CameraBatch:
        return batch.to(device)

    def count(self, batch: CameraBatch) -> int:
        return int(batch.images.shape[0])

    def describe(self, batch: CameraBatch) -> str:
        return f"keyframes {batch.index.tolist()} of the dataset"

    def forward(self, model: nn.Module, batch: CameraBatch) -> CameraOutput:
        if self.run.optim.depth_weight > 0:
            logits, depth = model(*batch.geometry(), return_depth=True)
            return CameraOutput(logits, depth)
        return CameraOutput(model(*batch.geometry()))

    def loss(self, output: CameraOutput, batch: CameraBatch) -> CameraLoss:
        logits = output.logits
        pos_weight = torch.tensor(self.run.optim.pos_weight, device=logits.device)
        bce = F.binary_cross_entropy_with_logits(
            logits.float(), batch.target, pos_weight=pos_weight
        )
        depth = None if output.depth is None else depth_cross_entropy(output.depth, batch.depth)
        total = bce if depth is None else bce + self.run.optim.depth_weight * depth
        dice = None
        if self.run.optim.dice_weight > 0:
            dice = soft_dice_loss(logits, batch.target)
            total = total + self.run.optim.dice_weight * dice
        return CameraLoss(
            total=total,
            bce=bce,
            depth=depth,
            iou=IouCounter.batch_iou(logits, batch.target),
            dice=dice,
        )

    def log_scalars(
        self, writer: RunWriter, step: int, terms: CameraLoss, output: CameraOutput
    ) -> None:
        return None

    def log_images(
        self,
        writer: RunWriter,
        step: int,
        model: nn.Module,
        batch: CameraBatch,
        output: CameraOutput,
    ) -> None:
        logits = output.logits
        for i in range(min(2, logits.shape[0])):
            writer.image(f"bev/{i}", bev_panel(logits[i, 0], batch.target[i, 0]), step)
            first = batch.images[i, 0].detach().float().cpu()
            writer.image(
                f"camera/{i}", (first - first.min()) / (first.max() - first.min() + 1e-6), step
            )


def run_steps(config: TrainConfig, num_samples: int, batch_size: int) -> int | None:
    """The optimiser steps :func:`predictor.engine.loop.fit` runs in total (``steps``, or
    ``epochs`` times this process's batches per epoch); None for an empty dataset."""
    if config.steps is not None:
        return config.steps
    if num_samples < 1 or config.epochs is None:
        return None
    dist_info = init_distributed()
    per_epoch = epoch_batches(
        num_samples, batch_size, config.seed, 0, dist_info.rank, dist_info.world_size
    )
    return config.epochs * len(per_epoch)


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
        depth_targets=run.optim.depth_weight > 0,
        seed=config.seed,
    )
    result = fit(
        CameraTask(run, total_steps=run_steps(config, len(dataset), run.optim.batch_size)),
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
