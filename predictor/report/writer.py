"""Evaluation reports: the plots as PNGs beside an ``index.html`` that opens from disk.

``dogm evaluate --report DIR`` writes one run's report, ``dogm ablation`` one for all its
rows; both are :func:`write_report`: ``DIR/index.html`` (title, plots, the metric tables of
:mod:`predictor.metrics.report`, the configs), one PNG per plot of
:data:`predictor.report.plots.REPORT_PLOTS` and ``results.json``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dogm_pipeline.render.animation import save_png
from predictor.engine.checkpoint import RUN_CONFIG_NAME, atomic_write_text
from predictor.metrics import json_safe
from predictor.report.html_page import PageImage, page_html
from predictor.report.plots import REPORT_PLOTS

#: The page of a report folder.
REPORT_PAGE = "index.html"
#: The results the page shows, as JSON beside it.
RESULTS_FILE = "results.json"


def write_report(
    out_dir: Path,
    *,
    title: str,
    runs: Mapping[str, Mapping[str, Any]],
    tables_markdown: str,
    configs: Mapping[str, Any],
    results: Any,
    notes: Sequence[str] = (),
) -> Path:
    """Write a report folder; returns the path of its ``index.html``.

    Args:
        out_dir: the folder (created; files of an earlier report are replaced).
        title: the page's title.
        runs: run label -> ``MetricSuite.compute()`` results, the plots' lines.
        tables_markdown: the metric tables (markdown of :mod:`predictor.metrics.report`).
        configs: name -> JSON-ready config shown on the page (run, evaluation, store).
        results: the full results, written to ``results.json``.
        notes: lines under the title.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    images = []
    for stem, (plot, caption) in REPORT_PLOTS.items():
        save_png(plot(runs), out_dir / f"{stem}.png")
        images.append(PageImage(file=f"{stem}.png", caption=caption))
    text = json.dumps(json_safe(results), indent=2, allow_nan=False)
    atomic_write_text(text + "\n", out_dir / RESULTS_FILE)
    page = page_html(
        title=title,
        images=images,
        tables_markdown=tables_markdown,
        configs=configs,
        notes=[*notes, f"Results as JSON: {RESULTS_FILE}."],
    )
    path = out_dir / REPORT_PAGE
    atomic_write_text(page, path)
    return path


def run_config_of(run: str | Path) -> dict[str, Any]:
    """The ``run.json`` of a run directory, or ``{"run": name}`` for a baseline name."""
    path = Path(run) / RUN_CONFIG_NAME
    if path.is_file():
        return dict(json.loads(path.read_text()))
    return {"run": str(run)}


def _store_config(report: Mapping[str, Any]) -> dict[str, Any]:
    return {"store": report.get("store"), "split": report.get("split")}


def write_evaluation_report(report: Mapping[str, Any], run: str | Path, out_dir: Path) -> Path:
    """The report of one :func:`predictor.evaluate.evaluate_on_store` result of ``run``."""
    from predictor.evaluate import report_markdown

    label = str(report.get("run", run))
    title = f"{label} on {report.get('store')} ({report.get('split')})"
    return write_report(
        out_dir,
        title=title,
        runs={label: report["metrics"]},
        tables_markdown=report_markdown(dict(report)),
        configs={
            "run": run_config_of(run),
            "evaluation": report.get("eval_config", {}),
            "data": _store_config(report),
        },
        results=report,
    )


def write_ablation_report(
    reports: Mapping[str, Mapping[str, Any]],
    markdown: str,
    out_dir: Path,
    *,
    run_dirs: Mapping[str, Path],
) -> Path:
    """The report of all rows of an ablation (label -> evaluation report), Table I beside
    the plots; ``run_dirs`` gives the run directory of each trained label."""
    first = next(iter(reports.values()))
    configs: dict[str, Any] = {"data": _store_config(first)}
    configs["evaluation"] = first.get("eval_config", {})
    for label in reports:
        configs[f"run {label}"] = run_config_of(run_dirs.get(label, label))
    return write_report(
        out_dir,
        title=f"Ablation on {first.get('store')} ({first.get('split')})",
        runs={label: r["metrics"] for label, r in reports.items()},
        tables_markdown=markdown,
        configs=configs,
        results=dict(reports),
    )
