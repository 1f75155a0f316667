"""HTML reports: complete (every linked image exists), offline (no http(s) URL), with the
tables and the config; PR curves from the suite's per-threshold counts."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from predictor.metrics import MetricSuite, MetricSuiteConfig, pr_auc
from predictor.report import REPORT_PAGE, write_ablation_report, write_evaluation_report
from predictor.report.html_page import markdown_to_html
from predictor.report.plots import precision_recall

P, H, W = 4, 16, 16


def _results(seed: int, *, warped: bool = True) -> dict[str, Any]:
    """MetricSuite results of a noisy prediction of a moving box."""
    rng = np.random.default_rng(seed)
    target = np.zeros((2, P + 1, H, W), np.float32)
    instance = np.zeros((2, P + 1, H, W), np.int64)
    for k in range(P + 1):
        target[:, k, 4:8, 2 + k : 6 + k] = 1.0
        instance[:, k, 4:8, 2 + k : 6 + k] = 1
    pred = np.clip(target[:, 1:] * 0.7 + rng.random((2, P, H, W)) * 0.4, 0.0, 1.0)
    flow = np.zeros((2, P, 2, H, W), np.float32)
    suite = MetricSuite(MetricSuiteConfig(two_wheelers_as_vehicles=False))
    suite.update(
        target_vehicle=target,
        pred_present=target[:, 0],
        pred_semantic=pred,
        pred_warped=pred[:, ::-1].copy() if warped else None,
        pred_flow_cells=flow if warped else None,
        target_flow_cells=flow,
        flow_valid=target[:, 1:] > 0,
        instance=instance,
        instance_dynamic=np.array([[False, True]] * 2),
    )
    return json.loads(json.dumps(suite.compute()))  # as read back from results JSON


def _report(results: dict[str, Any], run: str = "copy-present") -> dict[str, Any]:
    return {
        "run": run,
        "store": "/data/store.zarr",
        "split": "val",
        "eval_config": {"samples": 0, "batch_size": 4},
        "metrics": results,
        "multimodal": None,
    }


def _check_page(page: Path) -> str:
    text = page.read_text()
    assert not re.search(r"https?://", text), "the page must open without network access"
    sources = re.findall(r'<img src="([^"]+)"', text)
    assert sources, "the page shows plots"
    for src in sources:
        assert (page.parent / src).is_file(), src
    assert "<table>" in text and "IoU Sem" in text
    return text


def test_pr_curves_are_the_counts_behind_the_auc() -> None:
    results = _results(0)
    curves = results["pr_curves"]
    assert len(curves["thresholds"]) == results["settings"]["num_thresholds"]
    counts = curves["semantic"]["t+1"]
    positives, cells = 2 * 4 * 4, 2 * H * W
    assert counts["tp"][0] == positives and counts["fp"][0] == cells - positives  # pred > -eps
    assert counts["tp"][-1] == 0 and counts["fn"][-1] == positives  # pred > 1 + eps
    recall, precision = precision_recall(counts)
    assert recall[0] == 1.0 and precision[0] == pytest.approx(positives / cells)
    assert np.all(np.diff(recall) <= 0)  # thresholds rise: recall falls


def test_a_perfect_prediction_has_the_corner_of_the_curve() -> None:
    target = np.zeros((1, 8, 8))
    target[0, 2:5, 2:5] = 1.0
    suite = MetricSuite(MetricSuiteConfig(num_future_steps=1))
    suite.update(target_vehicle=np.stack([target, target], axis=1), pred_semantic=target[:, None])
    counts = suite.compute()["pr_curves"]["semantic"]["t+1"]
    recall, precision = precision_recall(counts)
    assert (1.0, 1.0) in set(zip(recall.tolist(), precision.tolist(), strict=True))
    assert pr_auc(target, target) == 1.0


def test_an_evaluation_report_is_complete_and_offline(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"preset": "tiny", "model": {"horizon": 4}}))
    page = write_evaluation_report(_report(_results(1), "tiny (run, step 3)"), run, tmp_path / "r")
    assert page == tmp_path / "r" / REPORT_PAGE
    text = _check_page(page)
    assert "tiny (run, step 3) on /data/store.zarr (val)" in text
    assert "&quot;preset&quot;: &quot;tiny&quot;" in text  # the run's config
    assert {p.name for p in page.parent.glob("*.png")} == {
        "pr_curves.png",
        "iou_auc_horizon.png",
        "retention.png",
        "epe_horizon.png",
    }
    assert json.loads((page.parent / "results.json").read_text())["split"] == "val"


def test_an_ablation_report_shows_every_row(tmp_path: Path) -> None:
    reports = {
        "tiny-both-vel": _report(_results(2)),
        "copy-present": _report(_results(3, warped=False)),
    }
    markdown = "| Run | IoU Sem |\n|---|---|\n| tiny-both-vel | 0.5 |\n| copy-present | 0.4 |\n"
    page = write_ablation_report(
        reports, markdown, tmp_path / "report", run_dirs={"tiny-both-vel": tmp_path / "nope"}
    )
    text = _check_page(page)
    assert text.count("<tr>") == 3 and "copy-present" in text and "tiny-both-vel" in text


def test_markdown_tables_become_escaped_html() -> None:
    html = markdown_to_html("### A <b>\n\n| x | y |\n|---|---|\n| 1 & 2 | - |\n\nplain > line\n")
    assert html.splitlines() == [
        "<h4>A &lt;b&gt;</h4>",
        "<table><thead><tr><th>x</th><th>y</th></tr></thead><tbody><tr><td>1 &amp; 2</td>"
        "<td>-</td></tr></tbody></table>",
        "<p>plain &gt; line</p>",
    ]
