"""Training loop: Adam, bf16 autocast on GPU, DDP under torchrun, atomic checkpoints,
exact resume, NaN guard, TensorBoard.

Data order is a pure function of (seed, epoch): each epoch is a ``torch.randperm`` drawn
from a generator seeded with both, split across DDP ranks, cut into batches. The data state
of a checkpoint is therefore (epoch, batch_in_epoch); together with the model, the
optimiser and the global RNG state (the CVAE's noise) a resumed run reproduces the
uninterrupted one bit for bit on CPU.

``train`` accepts any map-style torch Dataset whose samples ``collate_fn`` turns into a
:class:`~predictor.data.batch.WindowBatch` (the store Dataset, or
:class:`predictor.synthetic.SyntheticWindows`).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset

from predictor.checkpoint import (
    CHECKPOINT_FORMAT_VERSION,
    RUN_CONFIG_NAME,
    atomic_write_text,
    checkpoint_path,
    load_checkpoint,
    save_checkpoint,
)
from predictor.config import FlowGuidedConfig, RunConfig
from predictor.data.batch import WindowBatch
from predictor.errors import CheckpointError, ConfigError, PredictorError, TrainingDivergedError
from predictor.losses import LossTerms, compute_losses
from predictor.model import ModelOutput, build_model, future_gt_tensor
from predictor.synthetic import collate_windows

if TYPE_CHECKING:
    from dogm_pipeline.render.window_view import WindowView

CollateFn = Callable[[Sequence[Any]], WindowBatch]


#: Optimiser steps of a run that names neither steps nor epochs.
DEFAULT_TRAIN_STEPS = 1000


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """How long and how to train (the run's model/loss/optimiser are in RunConfig).

    Attributes:
        steps: optimiser steps in total (exclusive with ``epochs``).
        epochs: passes over the dataset in total (exclusive with ``steps``).
        seed: seeds the weights, the data order and the CVAE noise.
        checkpoint_every: steps between checkpoints (one is always written at the end).
        log_every: steps between TensorBoard scalars.
        image_every: steps between TensorBoard grid images (0: never).
        workers: DataLoader worker processes.
        device: ``auto`` (CUDA when available), ``cpu`` or ``cuda[:i]``.
        tensorboard: write TensorBoard events.
        resume: continue the run in ``out_dir`` from its checkpoint.
    """

    steps: int | None = None
    epochs: int | None = None
    seed: int = 0
    checkpoint_every: int = 500
    log_every: int = 10
    image_every: int = 200
    workers: int = 0
    device: str = "auto"
    tensorboard: bool = True
    resume: bool = False

    def __post_init__(self) -> None:
        if self.steps is None and self.epochs is None:
            object.__setattr__(self, "steps", DEFAULT_TRAIN_STEPS)
        if self.steps is not None and self.epochs is not None:
            raise ConfigError("give one of steps and epochs, not both")
        if self.steps is not None and self.steps < 1:
            raise ConfigError(f"steps must be >= 1, got {self.steps}")
        if self.epochs is not None and self.epochs < 1:
            raise ConfigError(f"epochs must be >= 1, got {self.epochs}")
        if self.checkpoint_every < 1:
            raise ConfigError(f"checkpoint_every must be >= 1, got {self.checkpoint_every}")
        if self.log_every < 1:
            raise ConfigError(f"log_every must be >= 1, got {self.log_every}")
        if self.image_every < 0:
            raise ConfigError(f"image_every must be >= 0, got {self.image_every}")
        if self.workers < 0:
            raise ConfigError(f"workers must be >= 0, got {self.workers}")
        if not (self.device in ("auto", "cpu") or self.device.startswith("cuda")):
            raise ConfigError(f"device must be auto, cpu or cuda[:i], got {self.device!r}")


@dataclass
class TrainResult:
    """What a training run did.

    Attributes:
        run_dir: the run directory.
        steps: optimiser steps done in total (including those before a resume).
        losses: the total loss of every step run by this call.
        windows_per_s: training throughput of this call (this process).
        checkpoint: path of the final checkpoint.
        model: the trained network (unwrapped from DDP, on the training device).
    """

    run_dir: Path
    steps: int
    losses: list[float] = field(default_factory=list)
    windows_per_s: float = 0.0
    checkpoint: Path | None = None
    model: nn.Module | None = None


@dataclass
class _Dist:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def _init_distributed() -> _Dist:
    """DDP when launched by torchrun (WORLD_SIZE > 1 in the environment), else one process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return _Dist()
    import torch.distributed as dist

    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if torch.cuda.is_available():
        torch.cuda.set_device(local_rank)  # before NCCL init: one GPU per process
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if torch.cuda.is_available() else "gloo")
    return _Dist(
        rank=dist.get_rank(),
        world_size=dist.get_world_size(),
        local_rank=local_rank,
    )


def resolve_device(name: str, dist_info: _Dist | None = None) -> torch.device:
    """``auto`` -> CUDA (this rank's GPU) when available, else CPU."""
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda", dist_info.local_rank if dist_info else 0)
        return torch.device("cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise PredictorError(
            f"device {name!r} requested but CUDA is not available; use --device cpu"
        )
    return device


def epoch_batches(
    num_windows: int, batch_size: int, seed: int, epoch: int, rank: int = 0, world_size: int = 1
) -> list[list[int]]:
    """The batches of window indices of one epoch for one rank (a function of its args).

    Every rank gets ``ceil(num_windows / world_size)`` indices (wrapping around, as
    DistributedSampler does), so all ranks run the same number of steps.
    """
    gen = torch.Generator().manual_seed(seed * 1_000_003 + epoch)
    perm = torch.randperm(num_windows, generator=gen).tolist()
    per_rank = math.ceil(num_windows / world_size)
    padded = (perm * math.ceil(per_rank * world_size / num_windows + 1))[: per_rank * world_size]
    mine = padded[rank::world_size]
    return [mine[i : i + batch_size] for i in range(0, len(mine), batch_size)]


def forward_train(model: nn.Module, run: RunConfig, batch: WindowBatch) -> ModelOutput:
    """The training forward pass: the latent is drawn from the future distribution."""
    future_gt = future_gt_tensor(batch.vehicle, batch.flow, batch.flow_valid)
    latent = "future" if isinstance(run.model, FlowGuidedConfig) else "present_mean"
    return model(batch.inputs, future_gt, latent)


def _check_finite(terms: LossTerms, step: int, batch: WindowBatch) -> None:
    if not torch.isfinite(terms.total.detach()):
        parts = ", ".join(f"{k}={v:.4g}" for k, v in terms.scalars().items())
        windows = batch.index.tolist()
        raise TrainingDivergedError(
            f"loss is not finite at step {step + 1} ({parts}) on windows {windows}; lower "
            "the learning rate, set grad_clip_norm, or check these windows for NaN inputs. "
            "The last good checkpoint is kept; resume with --resume after the fix."
        )


def train(
    dataset: Dataset,
    run: RunConfig,
    out_dir: Path,
    config: TrainConfig,
    *,
    collate_fn: CollateFn = collate_windows,
    on_step: Callable[[int, int, LossTerms], None] | None = None,
    preview: tuple[WindowView, WindowBatch] | None = None,
) -> TrainResult:
    """Train ``run`` on ``dataset`` into the run directory ``out_dir``.

    Args:
        dataset: map-style Dataset of window samples.
        run: model, loss and optimiser.
        out_dir: run directory (created); holds run.json, checkpoint.pt, tensorboard/.
        config: steps/epochs, seed, checkpointing, device.
        collate_fn: samples -> WindowBatch.
        on_step: called after every step with (step, total_steps, terms).
        preview: a fixed window (its view and a batch of it) whose truth and prediction
            go to TensorBoard every ``image_every`` steps.

    Returns:
        :class:`TrainResult`.

    Raises:
        CheckpointError: resume without a checkpoint, a fresh run over an existing one, or
            a checkpoint of another config / dataset size.
        TrainingDivergedError: the loss became NaN or infinite.
    """
    out_dir = Path(out_dir)
    dist_info = _init_distributed()
    device = resolve_device(config.device, dist_info)
    num_windows = len(dataset)  # type: ignore[arg-type]
    if num_windows < 1:
        raise PredictorError("the training dataset is empty; check the store and --split")
    batch_size = run.optim.batch_size
    ckpt_file = checkpoint_path(out_dir)

    torch.manual_seed(config.seed)
    model = build_model(run.model).to(device)
    optimizer = torch.optim.Adam(
        model.parameters(), lr=run.optim.learning_rate, weight_decay=run.optim.weight_decay
    )
    step = epoch = batch_in_epoch = 0
    if config.resume:
        state = load_checkpoint(ckpt_file)
        try:
            saved = RunConfig.from_json(state["config"])
        except (ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(f"bad config in {ckpt_file}: {exc}") from exc
        if saved != run:
            raise CheckpointError(
                f"{ckpt_file} was trained with another config (preset {saved.preset!r}, "
                f"batch {saved.optim.batch_size}); resume with the same preset and batch "
                "size, or train into a new --out"
            )
        if state["dataset_len"] != num_windows or state["seed"] != config.seed:
            raise CheckpointError(
                f"{ckpt_file} was trained on {state['dataset_len']} windows with seed "
                f"{state['seed']}, now {num_windows} windows with seed {config.seed}; resume "
                "on the same store, split and seed"
            )
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        step, epoch, batch_in_epoch = state["step"], state["epoch"], state["batch_in_epoch"]
        torch.set_rng_state(state["rng_cpu"])
        if device.type == "cuda" and state["rng_cuda"]:
            torch.cuda.set_rng_state_all(state["rng_cuda"])
    elif ckpt_file.exists():
        raise CheckpointError(
            f"{out_dir} already holds a run ({ckpt_file}); pass --resume to continue it or "
            "choose another --out"
        )
    if dist_info.is_main:
        atomic_write_text(run.to_json() + "\n", out_dir / RUN_CONFIG_NAME)

    steps_per_epoch = len(
        epoch_batches(num_windows, batch_size, config.seed, 0, dist_info.rank, dist_info.world_size)
    )
    total_steps = config.steps if config.steps is not None else config.epochs * steps_per_epoch  # type: ignore[operator]

    train_model: nn.Module = model
    if dist_info.world_size > 1:
        from torch.nn.parallel import DistributedDataParallel

        ids = [device.index] if device.type == "cuda" else None
        train_model = DistributedDataParallel(model, device_ids=ids)
    logger = None
    if config.tensorboard and dist_info.is_main:
        from predictor.run_log import RunLogger

        logger = RunLogger(out_dir, purge_step=step if config.resume else None)

    def write_checkpoint() -> None:
        if not dist_info.is_main:
            return
        rng_cuda = torch.cuda.get_rng_state_all() if device.type == "cuda" else []
        save_checkpoint(
            ckpt_file,
            {
                "format_version": CHECKPOINT_FORMAT_VERSION,
                "config": run.to_json(),
                "model": model.state_dict(),
                "optimizer": optimizer.state_dict(),
                "step": step,
                "epoch": epoch,
                "batch_in_epoch": batch_in_epoch,
                "dataset_len": num_windows,
                "seed": config.seed,
                "rng_cpu": torch.get_rng_state(),
                "rng_cuda": list(rng_cuda),
            },
        )

    use_amp = device.type == "cuda"
    result = TrainResult(run_dir=out_dir, steps=step)
    windows_done = 0
    t0 = time.perf_counter()
    model.train()
    try:
        while step < total_steps:
            batches = epoch_batches(
                num_windows, batch_size, config.seed, epoch, dist_info.rank, dist_info.world_size
            )
            loader = DataLoader(
                dataset,
                batch_sampler=batches[batch_in_epoch:],
                collate_fn=collate_fn,
                num_workers=config.workers,
                # A private generator: creating the iterator must not consume the global RNG.
                generator=torch.Generator().manual_seed(config.seed),
                pin_memory=device.type == "cuda",
            )
            for batch_cpu in loader:
                batch = batch_cpu.to(device)
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
                    output = forward_train(train_model, run, batch)
                terms = compute_losses(output, batch, run.loss)
                _check_finite(terms, step, batch)
                optimizer.zero_grad(set_to_none=True)
                terms.total.backward()
                if run.optim.grad_clip_norm is not None:
                    nn.utils.clip_grad_norm_(model.parameters(), run.optim.grad_clip_norm)
                optimizer.step()
                step += 1
                batch_in_epoch += 1
                windows_done += batch.inputs.shape[0]
                result.losses.append(float(terms.total.detach()))
                if logger is not None:
                    rate = windows_done / max(time.perf_counter() - t0, 1e-9)
                    if step % config.log_every == 0 or step == total_steps:
                        logger.scalars(step, terms, output, rate)
                    if config.image_every and step % config.image_every == 0:
                        logger.images(step, batch, output)
                        if preview is not None:
                            logger.preview(step, model, *preview)
                if on_step is not None:
                    on_step(step, total_steps, terms)
                if step % config.checkpoint_every == 0 and step < total_steps:
                    write_checkpoint()
                if step >= total_steps:
                    break
            if batch_in_epoch >= len(batches):
                epoch += 1
                batch_in_epoch = 0
        write_checkpoint()
    finally:
        if logger is not None:
            logger.close()
    result.steps = step
    result.windows_per_s = windows_done / max(time.perf_counter() - t0, 1e-9)
    result.checkpoint = ckpt_file
    result.model = model
    return result


def train_on_store(
    store: Path,
    run: RunConfig,
    out_dir: Path,
    config: TrainConfig,
    *,
    split: str | None = "train",
    on_step: Callable[[int, int, LossTerms], None] | None = None,
    preview_split: str | None = "val",
) -> TrainResult:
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
