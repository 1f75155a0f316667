"""The engine on a toy task: a resumed run equals the uninterrupted one, a resume checks the
task's config, the NaN guard names the samples."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch
from torch import nn

from predictor.engine import CheckpointError, TrainConfig, TrainingDivergedError, fit
from predictor.engine.tensorboard import RunWriter


@dataclass(frozen=True)
class _Loss:
    total: torch.Tensor

    def scalars(self) -> dict[str, float]:
        return {"mse": float(self.total.detach())}


@dataclass(frozen=True)
class _LineTask:
    """Fit y = 3 x + noise drawn by the model's forward (so the RNG state matters)."""

    width: int = 4
    batch_size: int = 3
    grad_clip_norm: float | None = 1.0
    sample_name: str = "points"

    def config_json(self) -> str:
        return json.dumps({"width": self.width})

    def resume_mismatch(self, saved: str) -> str | None:
        return None if json.loads(saved)["width"] == self.width else "width differs"

    def build_model(self) -> nn.Module:
        return nn.Sequential(nn.Linear(1, self.width), nn.Tanh(), nn.Linear(self.width, 1))

    def build_optimizer(self, model: nn.Module) -> torch.optim.Optimizer:
        return torch.optim.Adam(model.parameters(), lr=1e-2)

    def to_device(self, batch: torch.Tensor, device: torch.device) -> torch.Tensor:
        return batch.to(device)

    def count(self, batch: torch.Tensor) -> int:
        return int(batch.shape[0])

    def describe(self, batch: torch.Tensor) -> str:
        return f"points {batch[:, 0].tolist()}"

    def forward(self, model: nn.Module, batch: torch.Tensor) -> torch.Tensor:
        return model(batch[:, :1]) + 0.01 * torch.randn(batch.shape[0], 1)

    def loss(self, output: torch.Tensor, batch: torch.Tensor) -> _Loss:
        return _Loss(total=((output - batch[:, 1:]) ** 2).mean())

    def log_scalars(self, writer: RunWriter, step: int, terms: _Loss, output: torch.Tensor) -> None:
        return None

    def log_images(
        self, writer: RunWriter, step: int, batch: torch.Tensor, output: torch.Tensor
    ) -> None:
        return None


DATA = [torch.tensor([x / 10, 3 * x / 10]) for x in range(7)]


def test_resume_is_exact_and_checks_the_config(tmp_path: Path) -> None:
    full = fit(
        _LineTask(),
        DATA,
        tmp_path / "a",
        TrainConfig(steps=8, tensorboard=False),
        collate_fn=torch.stack,
    )
    fit(
        _LineTask(),
        DATA,
        tmp_path / "b",
        TrainConfig(steps=5, tensorboard=False),
        collate_fn=torch.stack,
    )
    rest = fit(
        _LineTask(),
        DATA,
        tmp_path / "b",
        TrainConfig(steps=8, tensorboard=False, resume=True),
        collate_fn=torch.stack,
    )
    assert rest.losses == full.losses[5:] and rest.steps == 8
    with pytest.raises(CheckpointError, match="another config: width differs"):
        fit(
            _LineTask(width=5),
            DATA,
            tmp_path / "b",
            TrainConfig(steps=9, tensorboard=False, resume=True),
            collate_fn=torch.stack,
        )
    with pytest.raises(CheckpointError, match="7 points with seed 0, now 6 points"):
        fit(
            _LineTask(),
            DATA[:6],
            tmp_path / "b",
            TrainConfig(steps=9, tensorboard=False, resume=True),
            collate_fn=torch.stack,
        )


def test_nan_guard_names_the_samples(tmp_path: Path) -> None:
    bad = [torch.tensor([float("nan"), 0.0])] * 3
    with pytest.raises(TrainingDivergedError, match=r"step 1 .* on points \[nan"):
        fit(
            _LineTask(),
            bad,
            tmp_path / "n",
            TrainConfig(steps=2, tensorboard=False),
            collate_fn=torch.stack,
        )
