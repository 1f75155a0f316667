"""What the predictor adds to a run's TensorBoard events: KL per latent dim, sigma, grids."""

from __future__ import annotations

import torch

from predictor.data.batch import WindowBatch
from predictor.engine.tensorboard import RunWriter
from predictor.losses import LossTerms
from predictor.model.outputs import ModelOutput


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
