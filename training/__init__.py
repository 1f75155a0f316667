"""The training engine every stage shares (the predictor, the camera semantics network).

- :mod:`~training.config`: :class:`TrainConfig`, how long and how to train;
- :mod:`~training.loop`: :func:`fit` and the :class:`TrainTask` a stage implements;
- :mod:`~training.checkpoint`: run directories, atomic checkpoints, ``weights_only`` reads;
- :mod:`~training.distributed`: one process or DDP under torchrun, the device;
- :mod:`~training.schedule`: the data order, a pure function of (seed, epoch, rank);
- :mod:`~training.tensorboard`: the event files of a run.

A top-level package (not under ``predictor/``) because the camera stage of
``dogm_pipeline/`` trains with it too and the pipeline never imports the predictor.
"""

from training.checkpoint import (
    CHECKPOINT_FORMAT_VERSION,
    CHECKPOINT_NAME,
    REQUIRED_KEYS,
    RUN_CONFIG_NAME,
    atomic_torch_save,
    atomic_write_text,
    checkpoint_path,
    file_sha256,
    load_checkpoint,
    save_checkpoint,
)
from training.config import DEFAULT_TRAIN_STEPS, TrainConfig
from training.distributed import DistInfo, init_distributed, resolve_device
from training.errors import CheckpointError, TrainingDivergedError, TrainingError
from training.loop import Losses, TrainResult, TrainTask, fit
from training.schedule import epoch_batches
from training.tensorboard import RunWriter

__all__ = [
    "CHECKPOINT_FORMAT_VERSION",
    "CHECKPOINT_NAME",
    "DEFAULT_TRAIN_STEPS",
    "REQUIRED_KEYS",
    "RUN_CONFIG_NAME",
    "CheckpointError",
    "DistInfo",
    "Losses",
    "RunWriter",
    "TrainConfig",
    "TrainResult",
    "TrainTask",
    "TrainingDivergedError",
    "TrainingError",
    "atomic_torch_save",
    "atomic_write_text",
    "checkpoint_path",
    "epoch_batches",
    "file_sha256",
    "fit",
    "init_distributed",
    "load_checkpoint",
    "resolve_device",
    "save_checkpoint",
]
