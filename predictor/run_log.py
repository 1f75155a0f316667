"""TensorBoard logging of a training run: loss terms, KL per latent dim, sigma, grids."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import torch
from torch import nn

from predictor.data.batch import WindowBatch
from predictor.losses import LossTerms
from predictor.model.outputs import ModelOutput

if TYPE_CHECKING:
    from dogm_pipeline.render.window_view import WindowView


def grid_panel(batch: WindowBatch, output: ModelOutput, sample: int = 0) -> torch.Tensor:
    """One image of a window: rows GT Y_t..t+P, predicted Y, warped W (zeros where absent).

    Returns:
        (3 H, (1 + P) W) float32 in [0, 1]; column 0 is the present step.
    """
    pred = output.prediction()
    gt = batch.vehicle[sample].detach().float().cpu()  # (1+P, H, W)
    steps, h, w = gt.shape
    blank = torch.zeros(h, w)
    sem = [pred.present[sample, 0].cpu()]
    warped = [pred.present[sample, 0].cpu()]
    for k in range(steps - 1):
        sem.append(blank if pred.semantic is None else pred.semantic[sample, k, 0].cpu())
        warped.append(blank if pred.warped is None else pred.warped[sample, k, 0].cpu())
    rows = [torch.cat(list(gt), dim=1), torch.cat(sem, dim=1), torch.cat(warped, dim=1)]
    return torch.cat(rows, dim=0).clamp(0.0, 1.0)


class RunLogger:
    """A SummaryWriter under ``run_dir/tensorboard`` (only on the process that logs).

    Args:
        run_dir: the run directory.
        purge_step: on resume, events at or after this step are dropped.
    """

    def __init__(self, run_dir: Path, purge_step: int | None = None):
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(
            log_dir=str(Path(run_dir) / "tensorboard"), purge_step=purge_step
        )

    def scalars(
        self, step: int, terms: LossTerms, output: ModelOutput, windows_per_s: float
    ) -> None:
        """Each loss term, KL per latent dim, present/future sigma, throughput."""
        for name, value in terms.scalars().items():
            self.writer.add_scalar(f"loss/{name}", value, step)
        if terms.kl_per_dim is not None:
            for i, v in enumerate(terms.kl_per_dim.detach().cpu().tolist()):
                self.writer.add_scalar(f"kl_per_dim/{i:02d}", v, step)
        for name, log_sigma in (
            ("present", output.present_log_sigma),
            ("future", output.future_log_sigma),
        ):
            if log_sigma is not None:
                sigma = torch.exp(log_sigma.detach().float())
                self.writer.add_scalar(f"sigma/{name}_mean", float(sigma.mean()), step)
                self.writer.add_histogram(f"sigma/{name}", sigma.cpu(), step)
        self.writer.add_scalar("speed/windows_per_s", windows_per_s, step)

    def images(self, step: int, batch: WindowBatch, output: ModelOutput, count: int = 2) -> None:
        """A few windows as GT / predicted / warped panels."""
        for i in range(min(count, batch.vehicle.shape[0])):
            self.writer.add_image(
                f"grids/{i}", grid_panel(batch, output, i), step, dataformats="HW"
            )

    def preview(self, step: int, model: nn.Module, view: WindowView, batch: WindowBatch) -> None:
        """A fixed (validation) window, truth against prediction: the prediction figure
        (``preview/figure``) and the grid panel (``preview/grids``); the model predicts
        with its latent at the present mean, in eval mode, and is put back as it was."""
        from dogm_pipeline.render.animation import figure_rgb
        from predictor.figures.prediction_figure import prediction_figure
        from predictor.figures.prediction_view import prediction_view_of

        was_training = model.training
        device = next(iter(model.parameters()), torch.empty(0)).device
        with torch.no_grad():
            model.eval()
            batch = batch.to(device)
            output = model(batch.inputs, None, "present_mean")
        model.train(was_training)
        pred = prediction_view_of(f"step {step}", output)
        self.writer.add_image(
            "preview/figure", figure_rgb(prediction_figure(view, pred)), step, dataformats="HWC"
        )
        self.writer.add_image("preview/grids", grid_panel(batch, output, 0), step, dataformats="HW")

    def close(self) -> None:
        """Flush and close the event file."""
        self.writer.flush()
        self.writer.close()
