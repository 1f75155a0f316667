"""The predictor's run directories: the engine's checkpoints (:mod:`predictor.engine.checkpoint`)
holding a :class:`~predictor.config.RunConfig`, and :func:`load_run` that rebuilds the network.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from torch import nn

from predictor.config import RunConfig
from predictor.engine.checkpoint import checkpoint_path
from predictor.engine.checkpoint import load_checkpoint as _load_checkpoint
from predictor.errors import CheckpointError

__all__ = ["TRAIN_HINT", "load_checkpoint", "load_run"]

#: What a missing predictor checkpoint tells the user to do.
TRAIN_HINT = "train first (dogm train STORE --out RUN)"


def load_checkpoint(path: Path) -> dict[str, Any]:
    """:func:`predictor.engine.checkpoint.load_checkpoint` with the predictor's hint."""
    return _load_checkpoint(path, train_hint=TRAIN_HINT)


def load_run(run_dir: Path) -> tuple[RunConfig, nn.Module, dict[str, Any]]:
    """The config, the trained network (CPU, eval mode) and the checkpoint of a run.

    Raises:
        CheckpointError: no or bad checkpoint, or weights that do not fit the config.
    """
    from predictor.model import build_model

    state = load_checkpoint(checkpoint_path(run_dir))
    try:
        config = RunConfig.from_json(state["config"])
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"bad config in {checkpoint_path(run_dir)}: {exc}") from exc
    model = build_model(config.model)
    try:
        model.load_state_dict(state["model"])
    except RuntimeError as exc:
        raise CheckpointError(
            f"weights in {checkpoint_path(run_dir)} do not fit preset {config.preset!r}: {exc}"
        ) from exc
    model.eval()
    return config, model, state
