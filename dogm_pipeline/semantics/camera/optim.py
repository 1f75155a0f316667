"""The camera model's optimiser: Adam (LSS: constant learning rate), optionally with a linear
warm-up and a cosine decay to zero over the run's steps.

The schedule's position is the optimiser's own step count, kept in its param groups (which
the engine's checkpoint holds): a resumed run continues the schedule where it stopped. The
horizon is the run's total steps (``--steps``, or ``--epochs`` times the steps per epoch); a
run resumed with a longer horizon continues on the new curve from its step count.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import torch

from dogm_pipeline.semantics.camera.config import CameraOptimConfig

#: Param-group key of the optimiser steps taken (saved and restored with the optimiser).
STEP_KEY = "schedule_step"
#: Param-group key of the learning rate the schedule scales.
BASE_LR_KEY = "base_lr"


def lr_factor(optim: CameraOptimConfig, step: int, total_steps: int | None) -> float:
    """Learning rate of optimiser step ``step`` (0-based) over the configured one.

    ``constant``: 1. ``cosine``: linear from 1 / warmup_steps to 1 over the first
    ``warmup_steps``, then ``0.5 (1 + cos(pi p))`` with p the fraction of the remaining steps
    done (1 at the first step after warm-up, 0 after the last step); constant when
    ``total_steps`` is None.
    """
    if optim.lr_schedule == "constant":
        return 1.0
    if step < optim.warmup_steps:
        return (step + 1) / optim.warmup_steps
    if total_steps is None:
        return 1.0
    span = max(1, total_steps - optim.warmup_steps)
    done = min(1.0, (step - optim.warmup_steps) / span)
    return 0.5 * (1.0 + math.cos(math.pi * done))


class ScheduledAdam(torch.optim.Adam):
    """Adam whose learning rate follows :func:`lr_factor` of its own step count.

    Args:
        params: the model's parameters.
        optim: learning rate, weight decay and schedule.
        total_steps: the run's optimiser steps in total (None: no decay).
    """

    def __init__(
        self,
        params: Iterable[torch.nn.Parameter],
        optim: CameraOptimConfig,
        total_steps: int | None,
    ):
        super().__init__(params, lr=optim.learning_rate, weight_decay=optim.weight_decay)
        self.optim = optim
        self.total_steps = total_steps
        for group in self.param_groups:
            group[STEP_KEY] = 0
            group[BASE_LR_KEY] = optim.learning_rate

    @torch.no_grad()
    def step(self, closure: Any = None) -> Any:
        for group in self.param_groups:
            factor = lr_factor(self.optim, int(group[STEP_KEY]), self.total_steps)
            group["lr"] = group[BASE_LR_KEY] * factor
            group[STEP_KEY] = int(group[STEP_KEY]) + 1
        return super().step(closure)
