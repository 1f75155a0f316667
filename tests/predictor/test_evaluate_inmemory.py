"""Evaluation through the metrics engineer's MetricSuite, on in-memory synthetic windows."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn
from torch.utils.data import Dataset

from data_schemas import v1
from predictor.baselines import CopyPresent
from predictor.config import preset
from predictor.evaluate import EvalConfig, EvaluationError, evaluate, report_markdown
from predictor.metrics import iou, pr_auc
from predictor.model import build_model
from predictor.model.outputs import ModelOutput
from predictor.synthetic import SyntheticWindowConfig, SyntheticWindows, collate_windows

torch.set_num_threads(1)

#: H = W of the hand-made windows
HAND_CELLS = 16


@pytest.fixture(scope="module")
def data():
    return SyntheticWindows(5, seed=2, config=SyntheticWindowConfig(grid_cells=32))


def _hand_window(index: int, rows: slice, col0: int, cols_per_step: int) -> dict:
    """One window holding one 4 x 4-cell vehicle whose columns at t+k start at
    ``col0 + cols_per_step * k`` (k = -2..4), covering whole cells (coverage 0 or 1)."""
    n = HAND_CELLS
    frames = np.zeros((v1.WINDOW_FRAMES, n, n), np.float32)  # t-2 .. t+4
    for f, offset in enumerate(v1.FRAME_OFFSETS):
        c = col0 + cols_per_step * offset
        frames[f, rows, max(c, 0) : c + 4] = 1.0
    moving = cols_per_step != 0
    past, present = frames[: v1.INPUT_FRAMES], frames[v1.PRESENT_INDEX :]
    future = frames[v1.PRESENT_INDEX + 1 :]
    channel = v1.INPUT_CHANNELS.index
    inputs = np.zeros((v1.INPUT_FRAMES, len(v1.INPUT_CHANNELS), n, n), np.float32)
    inputs[:, channel("dynamic" if moving else "static")] = past  # occupancy
    inputs[:, channel("semantics")] = past  # vehicle semantics
    flow = np.zeros((v1.FUTURE_FRAMES, 2, n, n), np.float32)
    flow[:, 0] = -cols_per_step * future  # centroid(t+k-1) - centroid(t+k), columns
    return {
        "inputs": torch.from_numpy(inputs),
        "vehicle": torch.from_numpy(present.copy()),
        "flow": torch.from_numpy(flow),
        "flow_valid": torch.from_numpy(future > 0),
        "instance": torch.from_numpy(present.astype(np.int64)),
        "instance_dynamic": torch.tensor([False, moving]),
        "index": torch.tensor(index, dtype=torch.int64),
    }


class _Windows(Dataset):
    """A map-style Dataset of the given sample dicts."""

    def __init__(self, samples: list[dict]) -> None:
        self.samples = samples

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> dict:
        return self.samples[i]


@pytest.fixture(scope="module")
def hand_data() -> _Windows:
    """Window 0: a vehicle moving one column per step; window 1: a parked one."""
    return _Windows(
        [
            _hand_window(0, slice(2, 6), col0=1, cols_per_step=1),
            _hand_window(1, slice(8, 12), col0=8, cols_per_step=0),
        ]
    )


class _FromTruth(nn.Module):
    """Predicts the binarised ground truth of the window it is given (found by its inputs),
    times ``scale``: 1 gives the perfect predictor, 0 the all-zero one."""

    def __init__(self, windows: _Windows, scale: float) -> None:
        super().__init__()
        self.windows = windows.samples
        self.scale = scale

    def forward(
        self, inputs: torch.Tensor, future_gt: torch.Tensor | None = None, latent: str = ""
    ) -> ModelOutput:
        del future_gt, latent
        rows = []
        for x in inputs:
            (match,) = [w for w in self.windows if torch.equal(w["inputs"], x.cpu())]
            rows.append((match["vehicle"] >= 0.5).float() * self.scale)
        truth = torch.stack(rows).to(inputs.device)  # (B, 5, H, W): t .. t+4
        return ModelOutput(
            present_logits=None,
            present_probs=truth[:, :1],
            future_logits=None,
            future_probs=truth[:, 1:, None],
            flow=None,
            warped=None,
        )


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
    assert "IoU Sem" in text and "Dynamic retained" in text and "Moving vehicles" in text


def test_copy_present_on_hand_made_windows_matches_hand_computed_values(hand_data):
    # The moving 4 x 4 block of window 0 overlaps its copy at t+k on 4 x (4 - k) cells, with
    # 4k false positives and 4k false negatives; the parked block of window 1 is a perfect
    # copy (16 cells). Summed over the split: IoU(t+k) = (32 - 4k) / (32 + 4k). One window
    # per batch, so a mean of per-batch IoUs ((4 - k) / (4 + k) and 1) would differ.
    results = evaluate(CopyPresent(), hand_data, EvalConfig(batch_size=1, device="cpu"))
    m = results["metrics"]
    assert m["num_windows"] == 2
    expected = {k: (8 - k) / (8 + k) for k in range(1, 5)}
    for k, value in expected.items():
        step = m["semantic"]["steps"][f"t+{k}"]
        assert step["iou"] == pytest.approx(value, abs=1e-12), k
        assert step["soft_iou"] == pytest.approx(value, abs=1e-12), k  # binary grids
    assert m["semantic"]["mean"]["iou"] == pytest.approx(np.mean(list(expected.values())))
    assert m["present"]["iou"] == pytest.approx(1.0)
    # Moving vehicles: the parked block's cells are not scored, leaving the moving block's
    # 4 (4 - k) / (16 + 4k) at t+k; its 16 cells at each of the 4 steps are the positives.
    moving = m["moving"]
    for k in range(1, 5):
        step = moving["semantic"]["steps"][f"t+{k}"]
        assert step["iou"] == pytest.approx((4 - k) / (4 + k), abs=1e-12), k
    assert moving["present"]["iou"] == pytest.approx(1.0)
    assert moving["num_dynamic_cells"] == 4 * 16
    assert moving["warped"] is None and moving["epe"] is None
    # Retention: the moving block keeps 12 >= 10 predicted cells at t+1 and 8 < 10 at t+2
    # (first lost there); the parked block keeps all 16.
    retention = m["retention"]["semantic"]
    assert (retention["dynamic"]["retained"], retention["dynamic"]["total"]) == (0, 1)
    assert retention["dynamic"]["lost_at_step"] == [0, 1]
    assert (retention["static"]["retained"], retention["static"]["total"]) == (1, 1)


@pytest.mark.parametrize("which", ["hand", "synthetic"])
def test_perfect_predictor_scores_one(which, hand_data, data):
    windows = hand_data if which == "hand" else _Windows([data[i] for i in range(len(data))])
    results = evaluate(_FromTruth(windows, 1.0), windows, EvalConfig(batch_size=2, device="cpu"))
    m = results["metrics"]
    for name in ("t+1", "t+2", "t+3", "t+4"):
        step = m["semantic"]["steps"][name]
        assert step["iou"] == pytest.approx(1.0, abs=1e-12), name
        assert step["pr_auc"] == pytest.approx(1.0, abs=1e-9), name
    assert m["present"]["iou"] == pytest.approx(1.0, abs=1e-12)
    assert m["present"]["pr_auc"] == pytest.approx(1.0, abs=1e-9)
    retention = m["retention"]["semantic"]
    for group in ("dynamic", "static"):
        assert retention[group]["retained"] == retention[group]["total"], group


def test_all_zero_predictor_scores_zero_iou_and_the_positive_rate_as_auc(hand_data):
    # A constant prediction puts every cell on one side of every inner threshold: the PR
    # curve is the single point (recall 1, precision = the positive rate) (CONVENTIONS.md
    # §6). Positives per step: 2 blocks of 16 cells out of 2 x 16 x 16 cells.
    results = evaluate(_FromTruth(hand_data, 0.0), hand_data, EvalConfig(device="cpu"))
    m = results["metrics"]
    positive_rate = 32 / (2 * HAND_CELLS * HAND_CELLS)
    for name in ("t+1", "t+2", "t+3", "t+4"):
        step = m["semantic"]["steps"][name]
        assert step["iou"] == 0.0, name
        assert step["soft_iou"] == 0.0, name
        assert step["pr_auc"] == pytest.approx(positive_rate, abs=1e-7), name
    assert m["present"]["iou"] == 0.0
    retention = m["retention"]["semantic"]
    assert retention["dynamic"]["retained"] == 0 and retention["dynamic"]["total"] == 1
    assert retention["static"]["retained"] == 0 and retention["static"]["total"] == 1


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
    assert out["metrics"]["present"] is None  # PredRNN predicts no present grid
    assert np.isfinite(out["metrics"]["semantic"]["mean"]["pr_auc"])
    # The reported IoU is the one of the model's own grids on those two windows, counted
    # here by hand: pred > 0.5 against coverage >= 0.5, TP, FP and FN summed per step.
    batch = collate_windows([data[0], data[1]])
    with torch.no_grad():
        semantic = model(batch.inputs, None, "present_mean").prediction().semantic
    assert semantic is not None
    pred, target = semantic[:, :, 0].numpy() > 0.5, batch.vehicle[:, 1:].numpy() >= 0.5
    values = []
    for k in range(4):
        tp = np.count_nonzero(pred[:, k] & target[:, k])
        union = np.count_nonzero(pred[:, k] | target[:, k])
        values.append(tp / union)
        step = out["metrics"]["semantic"]["steps"][f"t+{k + 1}"]
        assert step["iou"] == pytest.approx(values[-1], abs=1e-12), k
    assert out["metrics"]["semantic"]["mean"]["iou"] == pytest.approx(np.mean(values))
