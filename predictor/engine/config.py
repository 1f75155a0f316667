"""How long and how to train: the settings every stage's training shares."""

from __future__ import annotations

from dataclasses import dataclass

from predictor.engine.errors import ConfigError

#: Optimiser steps of a run that names neither steps nor epochs.
DEFAULT_TRAIN_STEPS = 1000


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """How long and how to train (the model, loss and optimiser are the task's).

    Attributes:
        steps: optimiser steps in total (exclusive with ``epochs``; neither: DEFAULT_TRAIN_STEPS).
        epochs: passes over the dataset in total (exclusive with ``steps``).
        seed: seeds the weights, the data order and any noise the model draws.
        checkpoint_every: steps between checkpoints (one is always written at the end).
        log_every: steps between TensorBoard scalars.
        image_every: steps between TensorBoard images (0: never).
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
