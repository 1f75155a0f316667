"""TensorBoard event files of a run (written only by the process that logs)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch


class RunWriter:
    """A SummaryWriter under ``run_dir/tensorboard``.

    Args:
        run_dir: the run directory.
        purge_step: on resume, events at or after this step are dropped.
    """

    def __init__(self, run_dir: Path, purge_step: int | None = None):
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(
            log_dir=str(Path(run_dir) / "tensorboard"), purge_step=purge_step
        )

    def scalars(self, prefix: str, values: Mapping[str, float], step: int) -> None:
        """``prefix/name`` for every value."""
        for name, value in values.items():
            self.writer.add_scalar(f"{prefix}/{name}", value, step)

    def scalar(self, tag: str, value: float, step: int) -> None:
        self.writer.add_scalar(tag, value, step)

    def histogram(self, tag: str, values: torch.Tensor, step: int) -> None:
        self.writer.add_histogram(tag, values, step)

    def image(self, tag: str, image: torch.Tensor, step: int) -> None:
        """(H, W) grey or (3, H, W) RGB float image in [0, 1]."""
        self.writer.add_image(tag, image, step, dataformats="HW" if image.ndim == 2 else "CHW")

    def rgb_image(self, tag: str, image: object, step: int) -> None:
        """(H, W, 3) uint8 RGB image (e.g. a rendered matplotlib figure)."""
        self.writer.add_image(tag, image, step, dataformats="HWC")

    def close(self) -> None:
        """Flush and close the event file."""
        self.writer.flush()
        self.writer.close()
