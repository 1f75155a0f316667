"""Training the predictor: a :class:`~predictor.engine.loop.TrainTask` of the flow-guided network
(or a baseline) run by the shared engine (:func:`predictor.engine.loop.fit`: Adam, bf16 autocast on
GPU, DDP under torchrun, atomic checkpoints, exact resume, NaN guard, TensorBoard).

``train`` accepts any map-style torch Dataset whose samples ``collate_fn`` turns into a
:class:`~predictor.data.batch.WindowBatch` (the store Dataset, or
:class:`predictor.synthetic.SyntheticWindows`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from torch import nn
from torch.utils.data import Dataset

from predictor.checkpoint import TRAIN_HINT
from predictor.config import FlowGuidedConfig, RunConfig
from predictor.data.batch import WindowBatch
from predictor.engine import DEFAULT_TRAIN_STEPS, TrainConfig, TrainResult, epoch_batches, fit
from predictor.engine import resolve_device as resolve_device
from predictor.engine.tensorboard import RunWriter
from predictor.losses import LossTerms, compute_losses
from predictor.model import ModelOutput, build_model, future_gt_tensor
from predictor.run_log import log_images, log_preview, log_scalars
from predictor.synthetic import collate_windows

if TYPE_CHECKING:
    from dogm_pipeline.render.window_view import WindowView

__all__ = [
    "DEFAULT_TRAIN_STEPS",
    "PredictorTask",
    "TrainConfig",
    "TrainResult",
    "epoch_batches",
    "forward_train",
    "resolve_device",
    "train",
    "train_on_store",
]

CollateFn = Callable[[Sequence[Any]], WindowBatch]


def forward_train(model: nn.Module, run: RunConfig, batch: WindowBatch) -> ModelOutput:
    """The training forward pass: the latent is drawn from the future distribution."""
    future_gt = future_gt_tensor(batch.vehicle, batch.flow, batch.flow_valid)
    latent = "future" if isinstance(run.model, FlowGuidedConfig) else "present_mean"
    return model(batch.inputs, future_gt, latent)


@dataclass(frozen=True)
class PredictorTask:
    """The predictor's model, loss and logging for :func:`predictor.engine.loop.fit`."""

    run: RunConfig
    sample_name: str = "windows"
    #: a fixed window (its view and a batch of it) drawn with every set of images
    preview: tuple[WindowView, WindowBatch] | None = None

    @property
    def batch_size(self) -> int:
        return self.run.optim.batch_size

    @property
    def grad_clip_norm(self) -> float | None:
        return self.run.optim.grad_clip_norm

    def config_json(self) -> str:
        return self.run.to_json()

    def resume_mismatch(self, saved_config_json: str) -> str | None:
        saved = RunConfig.from_json(saved_config_json)
        if saved == self.run:
            return None
        return (
            f"preset {saved.preset!r}, batch {saved.optim.batch_size}; resume with the same "
            "preset and batch size, or train into a new --out"
        )

    def build_model(self) -> nn.Module:
        return build_model(self.run.model)

    def build_optimizer(self, model: nn.Module) -> torch.optim.Optimizer:
        return torch.optim.Adam(
            model.parameters(),
            lr=self.run.optim.learning_rate,
            weight_decay=self.run.optim.weight_decay,
        )

    def to_device(self, batch: WindowBatch, device: torch.device) -> WindowBatch:
        return batch.to(device)

    def count(self, batch: WindowBatch) -> int:
        return int(batch.inputs.shape[0])

    def describe(self, batch: WindowBatch) -> str:
        return f"windows {batch.index.tolist()}"

    def forward(self, model: nn.Module, batch: WindowBatch) -> ModelOutput:
        # looked up at call time, so that tests can count the steps each preset takes
        return forward_train(model, self.run, batch)

    def loss(self, output: ModelOutput, batch: WindowBatch) -> LossTerms:
        return compute_losses(output, batch, self.run.loss)

    def log_scalars(
        self, writer: RunWriter, step: int, terms: LossTerms, output: ModelOutput
    ) -> None:
        log_scalars(writer, step, terms, output)

    def log_images(
        self,
        writer: RunWriter,
        step: int,
        model: nn.Module,
        batch: WindowBatch,
        output: ModelOutput,
    ) -> None:
        log_images(writer, step, batch, output)
        if self.preview is not None:
            log_preview(writer, step, model, *self.preview)


def train(
    dataset: Dataset,
    run: RunConfig,
    out_dir: Path,
    config: TrainConfig,
    *,
    collate_fn: CollateFn = collate_windows,
    on_step: Callable[[int, int, LossTerms], None] | None = None,
    preview: tuple[WindowView, WindowBatch] | None = None,
) -> TrainResult[LossTerms]:
    """Train ``run`` on ``dataset`` into the run directory ``out_dir``.

    Args:
        dataset: map-style Dataset of window samples.
        run: model, loss and optimiser.
        out_dir: run directory (created); holds run.json, checkpoint.pt, tensorboard/.
        config: steps/epochs, seed, checkpointing, device.
        collate_fn: samples -> WindowBatch.
        on_step: called after every step with (step, total_steps, terms).
        preview: a fixed window (its view and a batch of it) whose truth and prediction
            TensorBoard shows with every set of images.

    Raises:
        CheckpointError: resume without a checkpoint, a fresh run over an existing one, or
            a checkpoint of another config / dataset size.
        TrainingDivergedError: the loss became NaN or infinite.
    """
    return fit(
        PredictorTask(run, preview=preview),
        dataset,
        out_dir,
        config,
        collate_fn=collate_fn,
        on_step=on_step,
        train_hint=TRAIN_HINT,
    )


def train_on_store(
    store: Path,
    run: RunConfig,
    out_dir: Path,
    config: TrainConfig,
    *,
    split: str | None = "train",
    on_step: Callable[[int, int, LossTerms], None] | None = None,
    preview_split: str | None = "val",
) -> TrainResult[LossTerms]:
    """:func:`train` on one split of a store (None: every split), reading only the input
    channels the model uses; with TensorBoard images on, the first window of
    ``preview_split`` (else of the training data) is the fixed preview window."""
    from predictor.data.dataset import WindowDataset
    from predictor.data.dataset import collate_windows as store_collate
    from predictor.figures.prediction_view import preview_window

    dataset = WindowDataset(
        store,
        splits=None if split is None else [split],
        channels=run.model.input_channels,
    )
    preview = None
    if config.tensorboard and config.image_every:
        preview = preview_window(store, [preview_split, split])
    return train(
        dataset,
        run,
        out_dir,
        config,
        collate_fn=store_collate,
        on_step=on_step,
        preview=preview,
    )
