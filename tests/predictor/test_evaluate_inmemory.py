"""Evaluation through the metrics engineer's MetricSuite, on in-memory synthetic windows."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from predictor.baselines import CopyPresent
from predictor.config import preset
from predictor.evaluate import EvalConfig, EvaluationError, evaluate, report_markdown
from predictor.metrics import iou, pr_auc
from predictor.model import build_model
from predictor.synthetic import SyntheticWindowConfig, SyntheticWindows, collate_windows

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data():
    return SyntheticWindows(5, seed=2, config=SyntheticWindowConfig(grid_cells=32))


def test_copy_present_metrics_match_direct_computation(data):
    results = evaluate(CopyPresent(), data, EvalConfig(batch_size=2, device="cpu"))
    batch = collate_windows([data[i] for i in range(len(data))])
    sem_t = batch.inputs[:, -1, 5].numpy()
    target = batch.vehicle.numpy()
    m = results["metrics"]
    assert m["num_windows"] == 5
    for k in range(4):
        step = m["semantic"]["steps"][f"t+{k + 1}"]
        assert step["iou"] == pytest.approx(iou(sem_t, target[:, k + 1]))
        assert step["pr_auc"] == pytest.approx(pr_auc(sem_t, target[:, k + 1]), abs=1e-6)
    assert m["present"]["iou"] == pytest.approx(iou(sem_t, target[:, 0]))
    assert m["warped"] is None and m["epe"] is None  # no flow
    assert m["retention"]["semantic"]["static"]["total"] > 0
    assert results["multimodal"] is None
    json.dumps(results, allow_nan=False)  # strict JSON
    text = report_markdown({"run": "copy-present", "store": "mem", "split": "all", **results})
    assert "IoU Sem" in text and "Dynamic retained" in text


def test_multimodal_samples_and_diversity(data):
    torch.manual_seed(0)
    model = build_model(preset("tiny").model)
    results = evaluate(model, data, EvalConfig(samples=3, batch_size=4, device="cpu"))
    mm = results["multimodal"]
    assert mm["samples"] == 3
    assert set(mm["diversity"]) == {"semantic", "warped"}
    assert all(v > 0 for v in mm["diversity"].values())  # samples of an untrained CVAE differ
    m = results["metrics"]
    for section in ("semantic", "warped", "epe", "flow_grounded"):
        assert m[section] is not None, section
    assert set(m["semantic"]["steps"]) == {"t+1", "t+2", "t+3", "t+4"}
    assert mm["metrics"]["semantic"]["mean"]["iou"] is not None
    text = report_markdown({"run": "tiny", "store": "mem", "split": "all", **results})
    assert "diversity" in text and "Mean of the samples" in text


def test_deterministic_evaluation_is_repeatable(data):
    torch.manual_seed(0)
    model = build_model(preset("tiny-flow-vel").model)
    a = evaluate(model, data, EvalConfig(batch_size=2, device="cpu", max_windows=3))
    b = evaluate(model, data, EvalConfig(batch_size=3, device="cpu", max_windows=3))
    assert a["metrics"]["num_windows"] == 3
    assert a["metrics"]["semantic"] is None and a["metrics"]["warped"] is not None
    # Streaming counts do not depend on how windows are batched.
    assert a["metrics"]["warped"]["mean"]["pr_auc"] == pytest.approx(
        b["metrics"]["warped"]["mean"]["pr_auc"], abs=1e-12
    )


def test_samples_need_a_latent(data):
    model = build_model(preset("predrnn-tiny").model)
    with pytest.raises(EvaluationError, match="deterministic"):
        evaluate(model, data, EvalConfig(samples=4, device="cpu"))
    out = evaluate(model, data, EvalConfig(device="cpu", max_windows=2))
    assert out["metrics"]["semantic"]["mean"]["iou"] >= 0
    assert out["metrics"]["present"] is None  # PredRNN predicts no present grid
    assert np.isfinite(out["metrics"]["semantic"]["mean"]["pr_auc"])
