"""Run directories and checkpoints: atomic writes, ``torch.load(weights_only=True)`` reads.

A run directory holds:

- ``run.json``: the run's config (JSON, human-readable);
- ``checkpoint.pt``: the latest checkpoint, replaced atomically (tmp file + ``os.replace``);
- ``tensorboard/``: event files.

A checkpoint is a dict of tensors and plain Python values only (so that it loads with
``weights_only=True``): ``format_version``, ``config`` (JSON), ``model`` (state dict),
``optimizer`` (state dict), ``step``, ``epoch``, ``batch_in_epoch``, ``dataset_len``,
``seed``, ``rng_cpu`` (ByteTensor) and ``rng_cuda`` (list of ByteTensors, may be empty).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import torch

from predictor.engine.errors import CheckpointError

CHECKPOINT_FORMAT_VERSION = 1
CHECKPOINT_NAME = "checkpoint.pt"
RUN_CONFIG_NAME = "run.json"
REQUIRED_KEYS = (
    "format_version",
    "config",
    "model",
    "optimizer",
    "step",
    "epoch",
    "batch_in_epoch",
    "dataset_len",
    "seed",
    "rng_cpu",
    "rng_cuda",
)


def checkpoint_path(run_dir: Path) -> Path:
    """The latest checkpoint of a run directory."""
    return Path(run_dir) / CHECKPOINT_NAME


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def atomic_torch_save(obj: Any, path: Path) -> None:
    """``torch.save`` to ``path`` through a temporary file and ``os.replace``, so that a
    crash leaves either the old or the new file, never a truncated one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_name(path)
    try:
        with open(tmp, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(text: str, path: Path) -> None:
    """Write a text file atomically (tmp file + ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_name(path)
    tmp.write_text(text)
    os.replace(tmp, path)


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Validate the keys of ``state`` and write it atomically."""
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise ValueError(f"checkpoint state lacks {missing}")
    atomic_torch_save(state, path)


def load_checkpoint(path: Path, *, train_hint: str = "train into it first") -> dict[str, Any]:
    """Read a checkpoint with ``weights_only=True`` and check its format.

    Args:
        path: the checkpoint file.
        train_hint: what the missing-file message tells the user to do.

    Raises:
        CheckpointError: the file is missing, unreadable, or of another format version.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}; {train_hint}")
    if path.stat().st_size == 0:
        raise CheckpointError(
            f"checkpoint {path} is empty (0 bytes): it was truncated or never written; "
            "retrain into a new --out, or restore the file"
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt files
        # torch's messages run to paragraphs: the first sentence names the failure
        reason = " ".join(str(exc).split()).split(". ")[0][:200] or type(exc).__name__
        raise CheckpointError(
            f"cannot read checkpoint {path} ({reason}): the file is truncated or not a "
            "checkpoint; retrain into a new --out, or restore the file"
        ) from exc
    if not isinstance(state, dict):
        raise CheckpointError(f"{path} is not a dogm-flow checkpoint (not a dict)")
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(f"{path} is not a dogm-flow checkpoint: it lacks {missing}")
    if state["format_version"] != CHECKPOINT_FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has checkpoint format {state['format_version']}, this code reads "
            f"{CHECKPOINT_FORMAT_VERSION}; retrain or use a matching version of dogm-flow"
        )
    return state


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file (what a store records of the model that made it)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
