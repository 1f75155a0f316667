"""``dogm bench train``: training throughput (windows/s) and peak memory of a preset.

Runs full training steps (forward, loss, backward, Adam) on random tensors of the shapes a
store serves, so that it measures the model and not the loader. Peak memory is the process
peak RSS on CPU (``resource.getrusage``, whole process lifetime) and
``torch.cuda.max_memory_allocated`` on a GPU. For reference, the paper trained about
3.2 windows/s per V100 (23K windows x 20 epochs in 5 h on 8 V100).
"""

from __future__ import annotations

import resource
import sys
import time
from dataclasses import dataclass
from typing import Any

import torch

from data_schemas import v1
from predictor.config import RunConfig
from predictor.data.batch import INPUT_CHANNELS, WindowBatch
from predictor.errors import ConfigError
from predictor.losses import compute_losses
from predictor.model import build_model

PAPER_WINDOWS_PER_S_PER_V100 = 23_000 * 20 / (5 * 3600) / 8


@dataclass(frozen=True, kw_only=True)
class BenchTrainConfig:
    """Benchmark settings.

    Attributes:
        steps: timed training steps.
        warmup_steps: untimed steps first (allocator, kernels).
        grid_cells: H = W of the random windows (the store's grid for the paper's network).
        device: ``auto``, ``cpu`` or ``cuda[:i]``.
        seed: of the weights and the random tensors.
    """

    steps: int = 3
    warmup_steps: int = 1
    grid_cells: int = v1.GRID_CELLS
    device: str = "auto"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ConfigError(f"steps must be >= 1, got {self.steps}")
        if self.warmup_steps < 0:
            raise ConfigError(f"warmup_steps must be >= 0, got {self.warmup_steps}")
        if self.grid_cells < 16:
            raise ConfigError(f"grid_cells must be >= 16, got {self.grid_cells}")


def default_batch_size(run: RunConfig, device: str) -> int:
    """The batch of a benchmark that names none: the preset's, except 2 for a paper-size
    preset on a CPU (a step of 18 paper-size windows takes minutes on a laptop CPU)."""
    on_gpu = device.startswith("cuda") or (device == "auto" and torch.cuda.is_available())
    if on_gpu or run.preset.startswith(("tiny", "predrnn-tiny")):
        return run.optim.batch_size
    return 2


def random_batch(
    batch_size: int, grid_cells: int, horizon: int = v1.FUTURE_FRAMES, seed: int = 0
) -> WindowBatch:
    """A WindowBatch of random tensors with the shapes and dtypes of a store's windows."""
    g = torch.Generator().manual_seed(seed)
    b, p, n = batch_size, horizon, grid_cells
    return WindowBatch(
        inputs=torch.rand(b, v1.INPUT_FRAMES, len(INPUT_CHANNELS), n, n, generator=g),
        vehicle=(torch.rand(b, p + 1, n, n, generator=g) > 0.9).float(),
        flow=torch.randn(b, p, 2, n, n, generator=g) * 2.0,
        flow_valid=torch.rand(b, p, n, n, generator=g) > 0.5,
        instance=torch.randint(0, 8, (b, p + 1, n, n), generator=g),
        instance_dynamic=torch.rand(b, 8, generator=g) > 0.5,
        index=torch.arange(b),
    )


def _peak_rss_mb() -> float:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024.0 * 1024.0) if sys.platform == "darwin" else rss / 1024.0


def bench_train(run: RunConfig, config: BenchTrainConfig) -> dict[str, Any]:
    """Time ``config.steps`` training steps of ``run`` at its batch size.

    Returns:
        preset, device, batch_size, grid_cells, parameters, steps, s_per_step,
        windows_per_s, peak_rss_mb, peak_cuda_mb (None on CPU), torch_threads and the
        paper's reference figure.
    """
    from predictor.engine import resolve_device
    from predictor.train import forward_train

    device = resolve_device(config.device)
    torch.manual_seed(config.seed)
    model = build_model(run.model).to(device).train()
    optimizer = torch.optim.Adam(
        model.parameters(), lr=run.optim.learning_rate, weight_decay=run.optim.weight_decay
    )
    batch = random_batch(
        run.optim.batch_size, config.grid_cells, run.model.horizon, config.seed
    ).to(device)
    use_amp = device.type == "cuda"
    if use_amp:
        torch.cuda.reset_peak_memory_stats(device)

    def step() -> None:
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
            output = forward_train(model, run, batch)
        terms = compute_losses(output, batch, run.loss)
        optimizer.zero_grad(set_to_none=True)
        terms.total.backward()
        optimizer.step()

    for _ in range(config.warmup_steps):
        step()
    if use_amp:
        torch.cuda.synchronize(device)
    t0 = time.perf_counter()
    for _ in range(config.steps):
        step()
    if use_amp:
        torch.cuda.synchronize(device)
    elapsed = time.perf_counter() - t0
    windows = config.steps * run.optim.batch_size
    return {
        "preset": run.preset,
        "device": str(device) if device.type == "cpu" else torch.cuda.get_device_name(device),
        "batch_size": run.optim.batch_size,
        "grid_cells": config.grid_cells,
        "parameters": sum(p.numel() for p in model.parameters()),
        "steps": config.steps,
        "s_per_step": elapsed / config.steps,
        "windows_per_s": windows / elapsed,
        "peak_rss_mb": _peak_rss_mb(),
        "peak_cuda_mb": torch.cuda.max_memory_allocated(device) / 2**20 if use_amp else None,
        "torch_threads": torch.get_num_threads(),
        "bf16_autocast": use_amp,
        "paper_windows_per_s_per_v100": PAPER_WINDOWS_PER_S_PER_V100,
    }
