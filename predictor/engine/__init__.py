"""The training engine every stage shares (the predictor, the camera semantics network).

- :mod:`~predictor.engine.config`: :class:`TrainConfig`, how long and how to train;
- :mod:`~predictor.engine.loop`: :func:`fit` and the :class:`TrainTask` a stage implements;
- :mod:`~predictor.engine.checkpoint`: run directories, atomic checkpoints, ``weights_only`` reads;
- :mod:`~predictor.engine.distributed`: one process or DDP under torchrun, the device;
- :mod:`~predictor.engine.schedule`: the data order, a pure function of (seed, epoch, rank);
- :mod:`~predictor.engine.tensorboard`: the event files of a run.

It is torch machinery with no knowledge of windows or stores: the camera stage of
``dogm_pipeline/semantics/camera/`` (the pipeline's only torch code) trains with it too, and
that is the one place where the pipeline imports from ``predictor``.
"""

from predictor.engine.checkpoint import (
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
from predictor.engine.config import DEFAULT_TRAIN_STEPS, TrainConfig
from predictor.engine.distributed import DistInfo, init_distributed, resolve_device
from predictor.engine.errors import CheckpointError, TrainingDivergedError, TrainingError
from predictor.engine.loop import Losses, TrainResult, TrainTask, fit
from predictor.engine.schedule import epoch_batches
from predictor.engine.tensorboard import RunWriter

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
