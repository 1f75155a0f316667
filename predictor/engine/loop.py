"""The training loop every stage shares: Adam-style optimiser steps, bf16 autocast on GPU,
DDP under torchrun, atomic checkpoints, exact resume, NaN guard, TensorBoard.

Data order is a pure function of (seed, epoch): each epoch is a ``torch.randperm`` drawn
from a generator seeded with both, split across DDP ranks, cut into batches. The data state
of a checkpoint is therefore (epoch, batch_in_epoch); together with the model, the
optimiser and the global RNG state (any noise the model draws) a resumed run reproduces
the uninterrupted one bit for bit on CPU.

A stage plugs in with a :class:`TrainTask`: what the model is, how a batch becomes a loss,
what is logged. Everything else (order, resume, checkpoints, guards) lives here once.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset

from predictor.engine.checkpoint import (
    CHECKPOINT_FORMAT_VERSION,
    RUN_CONFIG_NAME,
    atomic_write_text,
    checkpoint_path,
    load_checkpoint,
    save_checkpoint,
)
from predictor.engine.config import TrainConfig
from predictor.engine.distributed import init_distributed, resolve_device
from predictor.engine.errors import CheckpointError, TrainingDivergedError, TrainingError
from predictor.engine.schedule import epoch_batches
from predictor.engine.tensorboard import RunWriter

B = TypeVar("B")
O = TypeVar("O")  # noqa: E741 - the model output type


class Losses(Protocol):
    """What a task's loss returns: the total to minimise and named scalars to log."""

    @property
    def total(self) -> torch.Tensor: ...

    def scalars(self) -> dict[str, float]: ...


L = TypeVar("L", bound=Losses)


class TrainTask(Protocol[B, O, L]):
    """One stage's model, loss and logging, as the loop needs them."""

    @property
    def sample_name(self) -> str:
        """What a sample is called in logs and throughput (``windows``, ``keyframes``)."""
        ...

    @property
    def batch_size(self) -> int:
        """Samples per optimiser step and process."""
        ...

    @property
    def grad_clip_norm(self) -> float | None:
        """Gradient norm clip (None: no clipping)."""
        ...

    def config_json(self) -> str:
        """The run's config as JSON (run.json and the checkpoint's ``config``)."""
        ...

    def resume_mismatch(self, saved_config_json: str) -> str | None:
        """None when a checkpoint of ``saved_config_json`` may be resumed by this task, else
        what differs and what to do (raises ValueError/KeyError/TypeError on bad JSON)."""
        ...

    def build_model(self) -> nn.Module: ...

    def build_optimizer(self, model: nn.Module) -> torch.optim.Optimizer: ...

    def to_device(self, batch: B, device: torch.device) -> B: ...

    def count(self, batch: B) -> int:
        """Samples in a batch."""
        ...

    def describe(self, batch: B) -> str:
        """Which samples a batch holds (named in the NaN guard's message)."""
        ...

    def forward(self, model: nn.Module, batch: B) -> O:
        """The training forward pass (run under autocast on GPU)."""
        ...

    def loss(self, output: O, batch: B) -> L:
        """The loss terms (run outside autocast, in float32)."""
        ...

    def log_scalars(self, writer: RunWriter, step: int, terms: L, output: O) -> None:
        """Scalars beyond ``loss/<name>`` and the throughput (may do nothing)."""
        ...

    def log_images(
        self, writer: RunWriter, step: int, model: nn.Module, batch: B, output: O
    ) -> None:
        """A few samples as pictures (``model`` may predict on fixed samples too)."""
        ...


@dataclass
class TrainResult(Generic[L]):
    """What a training run did.

    Attributes:
        run_dir: the run directory.
        steps: optimiser steps done in total (including those before a resume).
        losses: the total loss of every step run by this call.
        samples_per_s: training throughput of this call (this process).
        checkpoint: path of the final checkpoint.
        model: the trained network (unwrapped from DDP, on the training device).
    """

    run_dir: Path
    steps: int
    losses: list[float] = field(default_factory=list)
    samples_per_s: float = 0.0
    checkpoint: Path | None = None
    model: nn.Module | None = None


def _check_finite(terms: Losses, step: int, where: str) -> None:
    if not torch.isfinite(terms.total.detach()):
        parts = ", ".join(f"{k}={v:.4g}" for k, v in terms.scalars().items())
        raise TrainingDivergedError(
            f"loss is not finite at step {step + 1} ({parts}) on {where}; lower "
            "the learning rate, set grad_clip_norm, or check these samples for NaN inputs. "
            "The last good checkpoint is kept; resume with --resume after the fix."
        )


def _restore(
    task: TrainTask[Any, Any, Any],
    state: Mapping[str, Any],
    ckpt_file: Path,
    num_samples: int,
    seed: int,
) -> None:
    try:
        mismatch = task.resume_mismatch(state["config"])
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"bad config in {ckpt_file}: {exc}") from exc
    if mismatch is not None:
        raise CheckpointError(f"{ckpt_file} was trained with another config: {mismatch}")
    if state["dataset_len"] != num_samples or state["seed"] != seed:
        raise CheckpointError(
            f"{ckpt_file} was trained on {state['dataset_len']} {task.sample_name} with seed "
            f"{state['seed']}, now {num_samples} {task.sample_name} with seed {seed}; resume "
            "on the same data, split and seed"
        )


def fit(
    task: TrainTask[B, Any, L],
    dataset: Dataset,
    out_dir: Path,
    config: TrainConfig,
    *,
    collate_fn: Callable[[Sequence[Any]], B],
    on_step: Callable[[int, int, L], None] | None = None,
    train_hint: str = "train into it first",
) -> TrainResult[L]:
    """Train ``task`` on ``dataset`` into the run directory ``out_dir``.

    Args:
        task: model, optimiser, loss and logging of the stage.
        dataset: map-style Dataset of samples; one with a ``set_epoch(epoch)`` method is
            told each epoch before its loader starts (per-epoch augmentation that does not
            depend on the worker or on a resume).
        out_dir: run directory (created); holds run.json, checkpoint.pt, tensorboard/.
        config: steps/epochs, seed, checkpointing, device.
        collate_fn: samples -> batch.
        on_step: called after every step with (step, total_steps, terms).
        train_hint: what a resume without checkpoint tells the user to do.

    Raises:
        CheckpointError: resume without a checkpoint, a fresh run over an existing one, or
            a checkpoint of another config / dataset size.
        TrainingDivergedError: the loss became NaN or infinite.
    """
    out_dir = Path(out_dir)
    dist_info = init_distributed()
    device = resolve_device(config.device, dist_info)
    num_samples = len(dataset)  # type: ignore[arg-type]
    if num_samples < 1:
        raise TrainingError(
            f"the training dataset has no {task.sample_name}; check the data and the split"
        )
    batch_size = task.batch_size
    ckpt_file = checkpoint_path(out_dir)

    torch.manual_seed(config.seed)
    model = task.build_model().to(device)
    optimizer = task.build_optimizer(model)
    step = epoch = batch_in_epoch = 0
    if config.resume:
        state = load_checkpoint(ckpt_file, train_hint=train_hint)
        _restore(task, state, ckpt_file, num_samples, config.seed)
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

    steps_per_epoch = len(
        epoch_batches(num_samples, batch_size, config.seed, 0, dist_info.rank, dist_info.world_size)
    )
    total_steps = config.steps if config.steps is not None else config.epochs * steps_per_epoch  # type: ignore[operator]

    train_model: nn.Module = model
    if dist_info.world_size > 1:
        from torch.nn.parallel import DistributedDataParallel

        ids = [device.index] if device.type == "cuda" else None
        train_model = DistributedDataParallel(model, device_ids=ids)
    writer = (
        RunWriter(out_dir, purge_step=step if config.resume else None)
        if config.tensorboard and dist_info.is_main
        else None
    )

    def write_checkpoint() -> None:
        if not dist_info.is_main:
            return
        rng_cuda = torch.cuda.get_rng_state_all() if device.type == "cuda" else []
        save_checkpoint(
            ckpt_file,
            {
                "format_version": CHECKPOINT_FORMAT_VERSION,
                "config": task.config_json(),
                "model": model.state_dict(),
                "optimizer": optimizer.state_dict(),
                "step": step,
                "epoch": epoch,
                "batch_in_epoch": batch_in_epoch,
                "dataset_len": num_samples,
                "seed": config.seed,
                "rng_cpu": torch.get_rng_state(),
                "rng_cuda": list(rng_cuda),
            },
        )
        # written with the checkpoint it describes: a run that fails before its first
        # checkpoint (an unreadable chunk, a NaN) leaves no run.json that looks like a run
        atomic_write_text(task.config_json() + "\n", out_dir / RUN_CONFIG_NAME)

    use_amp = device.type == "cuda"
    result: TrainResult[L] = TrainResult(run_dir=out_dir, steps=step)
    samples_done = 0
    t0 = time.perf_counter()
    model.train()
    try:
        while step < total_steps:
            batches = epoch_batches(
                num_samples, batch_size, config.seed, epoch, dist_info.rank, dist_info.world_size
            )
            # a dataset that draws per-epoch randomness (augmentation) learns the epoch
            # before the workers of this epoch's loader start
            set_epoch = getattr(dataset, "set_epoch", None)
            if callable(set_epoch):
                set_epoch(epoch)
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
                batch = task.to_device(batch_cpu, device)
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
                    output = task.forward(train_model, batch)
                terms = task.loss(output, batch)
                _check_finite(terms, step, task.describe(batch))
                optimizer.zero_grad(set_to_none=True)
                terms.total.backward()
                if task.grad_clip_norm is not None:
                    nn.utils.clip_grad_norm_(model.parameters(), task.grad_clip_norm)
                optimizer.step()
                step += 1
                batch_in_epoch += 1
                samples_done += task.count(batch)
                result.losses.append(float(terms.total.detach()))
                if writer is not None:
                    if step % config.log_every == 0 or step == total_steps:
                        rate = samples_done / max(time.perf_counter() - t0, 1e-9)
                        writer.scalars("loss", terms.scalars(), step)
                        task.log_scalars(writer, step, terms, output)
                        writer.scalar(f"speed/{task.sample_name}_per_s", rate, step)
                    if config.image_every and step % config.image_every == 0:
                        task.log_images(writer, step, model, batch, output)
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
        if writer is not None:
            writer.close()
    result.steps = step
    result.samples_per_s = samples_done / max(time.perf_counter() - t0, 1e-9)
    result.checkpoint = ckpt_file
    result.model = model
    return result
