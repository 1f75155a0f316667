"""What the predictor adds to a run's TensorBoard events: KL per latent dim, sigma, grids,
and the prediction figure of a fixed validation window."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from predictor.data.batch import WindowBatch
from predictor.engine.tensorboard import RunWriter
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


def log_scalars(writer: RunWriter, step: int, terms: LossTerms, output: ModelOutput) -> None:
    """KL per latent dim and present/future sigma (the loop writes the loss terms)."""
    if terms.kl_per_dim is not None:
        for i, v in enumerate(terms.kl_per_dim.detach().cpu().tolist()):
            writer.scalar(f"kl_per_dim/{i:02d}", v, step)
    for name, log_sigma in (
        ("present", output.present_log_sigma),
        ("future", output.future_log_sigma),
    ):
        if log_sigma is not None:
            sigma = torch.exp(log_sigma.detach().float())
            writer.scalar(f"sigma/{name}_mean", float(sigma.mean()), step)
            writer.histogram(f"sigma/{name}", sigma.cpu(), step)


def log_images(
    writer: RunWriter, step: int, batch: WindowBatch, output: ModelOutput, count: int = 2
) -> None:
    """A few windows as GT / predicted / warped panels."""
    for i in range(min(count, batch.vehicle.shape[0])):
        writer.image(f"grids/{i}", grid_panel(batch, output, i), step)


def log_preview(
    writer: RunWriter, step: int, model: nn.Module, view: WindowView, batch: WindowBatch
) -> None:
    """A fixed (validation) window, truth against prediction: the prediction figure
    (``preview/figure``) and the grid panel (``preview/grids``); the model predicts with its
    latent at the present mean, in eval mode, and is put back as it was."""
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
    writer.rgb_image("preview/figure", figure_rgb(prediction_figure(view, pred)), step)
    writer.image("preview/grids", grid_panel(batch, output, 0), step)
