"""Evaluation of a trained run or a baseline on a store split (CONVENTIONS.md §6).

Deterministic mode draws the latent at the mean of the present distribution. Multimodal
mode (``samples`` = K >= 2) draws K futures from the present distribution per window; it
reports the metrics of the K-sample mean (the per-cell frequency of occupancy the paper
shows) and the diversity of the samples (mean pairwise L1 between them), so that a
collapsed CVAE shows as a diversity near 0.

All metrics go through :class:`predictor.metrics.MetricSuite` (streaming over the split).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset

from data_schemas import v1
from predictor.baselines.copy_present import COPY_PRESENT, CopyPresent
from predictor.data.batch import WindowBatch
from predictor.errors import ConfigError, PredictorError
from predictor.metrics import (
    DiversityAccumulator,
    MetricSuite,
    MetricSuiteConfig,
    json_safe,
    results_markdown,
)
from predictor.model.network import FlowGuidedPredictor
from predictor.model.outputs import ModelOutput, Prediction
from predictor.synthetic import collate_windows
from predictor.warp import backward_warp, flow_normalised_to_cells

CollateFn = Callable[[Sequence[Any]], WindowBatch]


class EvaluationError(PredictorError):
    """An evaluation that cannot run as asked (e.g. samples from a model without latent)."""


@dataclass(frozen=True, kw_only=True)
class EvalConfig:
    """How to evaluate.

    Attributes:
        samples: K futures per window from the present distribution (0 or 1: the
            deterministic mean only; the paper used 100).
        batch_size: windows per forward pass.
        workers: DataLoader worker processes.
        device: ``auto`` (CUDA when available), ``cpu`` or ``cuda[:i]``.
        seed: seeds the multimodal samples.
        max_windows: evaluate only the first N windows of the split (None: all).
        two_wheelers_as_vehicles: the ground-truth setting, stated in every table.
    """

    samples: int = 0
    batch_size: int = 4
    workers: int = 0
    device: str = "auto"
    seed: int = 0
    max_windows: int | None = None
    two_wheelers_as_vehicles: bool = False

    def __post_init__(self) -> None:
        if self.samples < 0:
            raise ConfigError(f"samples must be >= 0, got {self.samples}")
        if self.batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1, got {self.batch_size}")
        if self.workers < 0:
            raise ConfigError(f"workers must be >= 0, got {self.workers}")
        if self.max_windows is not None and self.max_windows < 1:
            raise ConfigError(f"max_windows must be >= 1 or None, got {self.max_windows}")
        if not (self.device in ("auto", "cpu") or self.device.startswith("cuda")):
            raise ConfigError(f"device must be auto, cpu or cuda[:i], got {self.device!r}")


def _update_suite(suite: MetricSuite, batch: WindowBatch, pred: Prediction) -> None:
    """Feed one batch of probabilities (any device) into the suite (numpy, CPU)."""
    p = suite.config.num_future_steps

    def np_(t: torch.Tensor | None) -> np.ndarray | None:
        return None if t is None else t.detach().float().cpu().numpy()

    warped_origin = None
    flow_cells = None
    if pred.flow is not None:
        flow_cells = flow_normalised_to_cells(pred.flow)
        b, _, h, w = batch.vehicle.shape
        # Flow-grounded occupancy: GT(t+k-1) warped by F_hat(t+k), on the model's device.
        origin = batch.vehicle[:, :p].float().to(pred.flow.device).reshape(b * p, 1, h, w)
        warped_origin = (
            backward_warp(origin, pred.flow.reshape(b * p, 2, h, w)).reshape(b, p, h, w).clamp(0, 1)
        )
    suite.update(
        target_vehicle=batch.vehicle.float().cpu().numpy(),
        pred_present=np_(pred.present[:, 0]) if pred.present_predicted else None,
        pred_semantic=np_(None if pred.semantic is None else pred.semantic[:, :, 0]),
        pred_warped=np_(None if pred.warped is None else pred.warped[:, :, 0]),
        pred_flow_cells=np_(flow_cells),
        target_flow_cells=batch.flow.float().cpu().numpy(),
        flow_valid=batch.flow_valid.cpu().numpy(),
        warped_origin_occupancy=np_(warped_origin),
        instance=batch.instance.cpu().numpy(),
        instance_dynamic=batch.instance_dynamic.cpu().numpy(),
    )


def _mean_prediction(outputs: list[ModelOutput]) -> Prediction:
    preds = [o.prediction() for o in outputs]

    def mean(field: str) -> torch.Tensor | None:
        values = [getattr(p, field) for p in preds]
        return None if values[0] is None else torch.stack(values).mean(dim=0)

    present = mean("present")
    assert present is not None
    return Prediction(
        present=present,
        semantic=mean("semantic"),
        warped=mean("warped"),
        flow=mean("flow"),
        present_predicted=preds[0].present_predicted,
    )


def _samples_array(outputs: list[ModelOutput], field: str) -> np.ndarray | None:
    """(B, K, P, H, W) probabilities of one grid kind across the K samples."""
    values = [getattr(o.prediction(), field) for o in outputs]
    if values[0] is None:
        return None
    return torch.stack(values, dim=1)[:, :, :, 0].cpu().numpy()


@torch.no_grad()
def evaluate(
    model: nn.Module,
    dataset: Dataset,
    config: EvalConfig,
    *,
    horizon: int = 4,
    collate_fn: CollateFn = collate_windows,
) -> dict[str, Any]:
    """Every metric of CONVENTIONS.md §6 for a model on a dataset.

    Args:
        model: a predictor (``forward(inputs, future_gt, latent) -> ModelOutput``); K >= 2
            samples need a :class:`FlowGuidedPredictor`.
        dataset: map-style Dataset of window samples.
        config: samples, batch size, device.
        horizon: future steps P of the model.
        collate_fn: samples -> WindowBatch.

    Returns:
        ``{"metrics": MetricSuite results (deterministic), "multimodal": None or
        {"samples": K, "diversity": {"semantic", "warped"}, "metrics": results of the
        K-sample mean}, "windows_per_s": float}``, strict-JSON safe (NaN -> None).
    """
    from predictor.engine import resolve_device

    multimodal = config.samples >= 2
    if multimodal and not isinstance(model, FlowGuidedPredictor):
        raise EvaluationError(
            f"--samples {config.samples} needs a flow-guided run with a latent distribution; "
            f"{type(model).__name__} is deterministic (use --samples 0)"
        )
    device = resolve_device(config.device)
    model = model.to(device).eval()
    n = len(dataset)  # type: ignore[arg-type]
    if config.max_windows is not None:
        n = min(n, config.max_windows)
    if n < 1:
        raise EvaluationError("the evaluation dataset is empty; check the store and --split")
    indices = list(range(n))
    loader = DataLoader(
        dataset,
        batch_sampler=[indices[i : i + config.batch_size] for i in range(0, n, config.batch_size)],
        collate_fn=collate_fn,
        num_workers=config.workers,
    )
    suite_cfg = MetricSuiteConfig(
        num_future_steps=horizon, two_wheelers_as_vehicles=config.two_wheelers_as_vehicles
    )
    suite = MetricSuite(suite_cfg)
    mm_suite = MetricSuite(suite_cfg) if multimodal else None
    diversity = {"semantic": DiversityAccumulator(), "warped": DiversityAccumulator()}
    torch.manual_seed(config.seed)
    t0 = time.perf_counter()
    for batch_cpu in loader:
        batch = batch_cpu.to(device)
        out: ModelOutput = model(batch.inputs, None, "present_mean")
        _update_suite(suite, batch_cpu, out.prediction())
        if mm_suite is not None:
            assert isinstance(model, FlowGuidedPredictor)
            samples = model.sample(batch.inputs, config.samples)
            _update_suite(mm_suite, batch_cpu, _mean_prediction(samples))
            for kind, acc in diversity.items():
                arr = _samples_array(samples, kind)
                if arr is not None:
                    acc.update(arr)
    elapsed = time.perf_counter() - t0
    results: dict[str, Any] = {
        "metrics": suite.compute(),
        "multimodal": None,
        "windows_per_s": n / max(elapsed, 1e-9),
    }
    if mm_suite is not None:
        results["multimodal"] = {
            "samples": config.samples,
            "diversity": {k: acc.compute() for k, acc in diversity.items() if acc.num_windows},
            "metrics": mm_suite.compute(),
        }
    return json_safe(results)


def report_markdown(report: dict[str, Any]) -> str:
    """The markdown of an :func:`evaluate_on_store` report: Table I / II layout, then the
    multimodal metrics and diversity when present."""
    title = f"{report.get('run', 'model')} on {report.get('store', '?')} ({report.get('split')})"
    text = results_markdown(report["metrics"], title=title)
    if report.get("semantics"):
        text = f"Semantics input: {report['semantics']}\n\n" + text
    mm = report.get("multimodal")
    if mm:
        div = ", ".join(f"{k} {v:.4f}" for k, v in mm["diversity"].items() if v is not None)
        text += (
            f"\nMultimodal: {mm['samples']} samples from the present distribution; "
            f"diversity (mean pairwise L1 between samples): {div or 'n/a'}\n\n"
        )
        text += results_markdown(mm["metrics"], title="Mean of the samples")
    return text


def load_predictor(run: str | Path) -> tuple[str, nn.Module, int]:
    """(label, model, horizon) of a run directory or of the name ``copy-present``."""
    from predictor.checkpoint import load_run

    if str(run) == COPY_PRESENT:
        baseline = CopyPresent()
        return COPY_PRESENT, baseline, baseline.horizon
    config, model, state = load_run(Path(run))
    return f"{config.preset} ({Path(run).name}, step {state['step']})", model, config.model.horizon


def evaluate_on_store(
    run: str | Path, store: Path, config: EvalConfig, *, split: str | None = "val"
) -> dict[str, Any]:
    """Evaluate a run directory (or ``copy-present``) on one split of a store.

    Returns:
        The dict of :func:`evaluate` plus ``run``, ``store``, ``split``, ``eval_config`` and
        ``semantics`` (the store's semantics source; the oracle is named the upper bound).
    """
    from dataclasses import replace

    from predictor.data.dataset import WindowDataset
    from predictor.data.dataset import collate_windows as store_collate

    label, model, horizon = load_predictor(run)
    dataset = WindowDataset(store, splits=None if split is None else [split])
    config = replace(config, two_wheelers_as_vehicles=dataset.ground_truth.include_two_wheelers)
    results = evaluate(model, dataset, config, horizon=horizon, collate_fn=store_collate)
    return {
        "run": label,
        "store": str(store),
        "split": split,
        "semantics": v1.semantics_label(v1.open_store(store).attributes.semantics),
        "eval_config": asdict(config),
        **results,
    }
