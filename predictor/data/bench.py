"""Loader throughput: windows per second read from a store on disk, with and without a
training step behind the loader (so that a starving step shows)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch

from predictor.data.batch import WindowBatch
from predictor.data.dataset import WindowDataset, collate_windows
from predictor.errors import ConfigError, StoreError


def _step_fn(preset_name: str) -> tuple[Callable[[WindowBatch], None], tuple[str, ...]]:
    """One CPU training step of a preset (forward, losses, backward, Adam) and its input
    channels; weights seeded, so every run times the same model."""
    from predictor.config import preset
    from predictor.losses import compute_losses
    from predictor.model import build_model
    from predictor.train import forward_train

    run = preset(preset_name)
    torch.manual_seed(0)
    model = build_model(run.model).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=run.optim.learning_rate)

    def step(batch: WindowBatch) -> None:
        batch = batch.to("cpu")  # a compact batch becomes the model's dtypes here
        terms = compute_losses(forward_train(model, run, batch), batch, run.loss)
        optimizer.zero_grad(set_to_none=True)
        terms.total.backward()
        optimizer.step()

    return step, tuple(run.model.input_channels)


def _time_loader(
    ds: WindowDataset,
    *,
    batch_size: int,
    num_workers: int,
    epochs: int,
    step: Callable[[WindowBatch], None] | None,
) -> dict[str, Any]:
    """Windows per second through a DataLoader (the first batch untimed: worker start-up,
    file cache), each batch handed to ``step`` when given."""
    loader = torch.utils.data.DataLoader(
        ds,
        batch_size=batch_size,
        num_workers=num_workers,
        collate_fn=collate_windows,
        shuffle=True,
        persistent_workers=num_workers > 0,
        pin_memory=torch.cuda.is_available(),
        generator=torch.Generator().manual_seed(0),
    )
    it = iter(loader)
    first = next(it)
    if step is not None:
        step(first)  # the step's own first call (allocator) is untimed too
    windows, step_s, t0 = 0, 0.0, time.perf_counter()
    batches = 0
    for epoch in range(epochs):
        for batch in it if epoch == 0 else loader:
            windows += int(batch.index.numel())
            batches += 1
            if step is not None:
                ts = time.perf_counter()
                step(batch)
                step_s += time.perf_counter() - ts
    seconds = time.perf_counter() - t0
    return {
        "workers": num_workers,
        "compact": ds.compact,
        "train_step": step is not None,
        "windows_read": windows,
        "seconds": seconds,
        "windows_per_s": windows / seconds if seconds > 0 else float("nan"),
        # what a worker sends per window (pickled into shared memory)
        "bytes_per_window": first.nbytes // max(int(first.index.numel()), 1),
        # seconds the step waited for the loader: the loop's time outside the step
        "waiting_s": seconds - step_s if step is not None else None,
    }


def bench_loader(
    store: Path,
    *,
    batch_size: int = 4,
    workers: Sequence[int] = (0, 1, 2),
    epochs: int = 2,
    channels: tuple[str, ...] | None = None,
    train_preset: str | None = "tiny",
) -> dict[str, Any]:
    """Read every complete window ``epochs`` times through a DataLoader per worker count,
    in the float32 batches of the model and the compact ones that cross processes; then,
    with ``train_preset``, the compact loader feeding that preset's CPU training step.

    Returns:
        store, windows_in_store, batch_size, ``runs`` (one dict per run: workers, compact,
        train_step, windows_read, seconds, windows_per_s, bytes_per_window, waiting_s) and
        ``step_only_windows_per_s``: the step alone on one batch read once (the rate the
        loader must keep up with).
    """
    if epochs < 1 or batch_size < 1:
        raise ConfigError(f"epochs and batch size must be >= 1, got {epochs} and {batch_size}")
    if not workers or min(workers) < 0:
        raise ConfigError(f"worker counts must be >= 0, got {list(workers)}")
    full = WindowDataset(store, channels=channels)
    if len(full) == 0:
        raise StoreError(f"store {store} has no complete window to read; run dogm validate {store}")
    compact = WindowDataset(store, channels=channels, compact=True)
    runs = [
        _time_loader(ds, batch_size=batch_size, num_workers=n, epochs=epochs, step=None)
        for n in workers
        for ds in (full, compact)
    ]
    step_only = None
    if train_preset is not None:
        step, step_channels = _step_fn(train_preset)
        fed = _with_channels(compact, step_channels)
        batch = collate_windows(fed.__getitems__(list(range(min(batch_size, len(fed))))))
        step(batch)  # untimed first call
        reps = max(2, epochs)
        t0 = time.perf_counter()
        for _ in range(reps):
            step(batch)
        step_only = reps * int(batch.index.numel()) / (time.perf_counter() - t0)
        runs += [
            _time_loader(fed, batch_size=batch_size, num_workers=n, epochs=epochs, step=step)
            for n in workers
        ]
    return {
        "store": str(store),
        "windows_in_store": len(full),
        "batch_size": batch_size,
        "train_preset": train_preset,
        "runs": runs,
        "step_only_windows_per_s": step_only,
    }


def _with_channels(ds: WindowDataset, channels: Sequence[str]) -> WindowDataset:
    """The dataset ``ds`` serving ``channels`` (a new dataset over the same store)."""
    if tuple(channels) == ds.channels:
        return ds
    return WindowDataset(ds.store, channels=channels, compact=ds.compact)
