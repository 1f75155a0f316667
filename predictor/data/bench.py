"""Loader throughput: windows per second read from a store on disk."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import torch

from predictor.data.dataset import WindowDataset, collate_windows
from predictor.errors import StoreError


def bench_loader(
    store: Path,
    *,
    batch_size: int = 4,
    num_workers: int = 0,
    epochs: int = 2,
    channels: tuple[str, ...] | None = None,
) -> dict[str, Any]:
    """Read every complete window ``epochs`` times through a DataLoader and time it.

    The first batch (worker start-up, file cache warm-up) is excluded from the timing.
    """
    ds = WindowDataset(store, channels=channels)
    if len(ds) == 0:
        raise StoreError(f"store {store} has no complete window to read; run dogm validate {store}")
    loader = torch.utils.data.DataLoader(
        ds,
        batch_size=batch_size,
        num_workers=num_workers,
        collate_fn=collate_windows,
        shuffle=True,
        persistent_workers=num_workers > 0,
        generator=torch.Generator().manual_seed(0),
    )
    it = iter(loader)
    next(it)
    windows, t0 = 0, time.perf_counter()
    for batch in it:
        windows += int(batch.index.numel())
    for _ in range(epochs - 1):
        for batch in loader:
            windows += int(batch.index.numel())
    seconds = time.perf_counter() - t0
    return {
        "store": str(store),
        "windows_in_store": len(ds),
        "windows_read": windows,
        "seconds": seconds,
        "windows_per_s": windows / seconds if seconds > 0 else float("nan"),
        "batch_size": batch_size,
        "num_workers": num_workers,
    }
