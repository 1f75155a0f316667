"""Evaluation plots from :class:`~predictor.metrics.MetricSuite` results, one or many runs.

Each function takes ``runs``: run label -> results dict (``MetricSuite.compute()``, or its
JSON round trip) and returns a matplotlib ``Figure``; the semantic grids are drawn with
solid lines, the warped grids dashed, one colour per run. A run without a section (no flow
head: no warped grids, no EPE) is left out of that plot, and a plot with no run says so.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from dogm_pipeline.render.style import FIGURE_TITLE_PT, LABEL_PT, SMALL_PT, TITLE_PT
from predictor.metrics import GRID_KINDS, step_keys

Runs = Mapping[str, Mapping[str, Any]]
_LINESTYLES = {"semantic": "-", "warped": "--"}
_RUN_COLORMAP = "tab10"


def run_colors(labels: list[str]) -> dict[str, tuple[float, ...]]:
    """One qualitative colour per run label, in order."""
    cmap = colormaps[_RUN_COLORMAP]
    return {label: tuple(cmap(i % cmap.N)) for i, label in enumerate(labels)}


def _horizons(runs: Runs) -> tuple[list[str], list[float]]:
    """Step keys t+1..t+P and their times in seconds (from the first run's settings)."""
    settings = next(iter(runs.values())).get("settings") or {}
    p = int(settings.get("num_future_steps", 4))
    step_s = float(settings.get("step_s", 0.5))
    return step_keys(p), [(k + 1) * step_s for k in range(p)]


def precision_recall(counts: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(recall, precision) per threshold of streaming PR counts ``{"tp", "fp", "fn"}``.

    Thresholds where nothing is predicted positive (TP + FP = 0) are dropped: their
    precision is undefined.
    """
    tp = np.asarray(counts["tp"], dtype=np.float64)
    fp = np.asarray(counts["fp"], dtype=np.float64)
    fn = np.asarray(counts["fn"], dtype=np.float64)
    keep = (tp + fp) > 0
    positives = tp + fn
    recall = np.divide(tp, positives, out=np.zeros_like(tp), where=positives > 0)
    precision = np.divide(tp, tp + fp, out=np.zeros_like(tp), where=keep)
    return recall[keep], precision[keep]


def _note(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=TITLE_PT)


def _finish(ax: Axes, drawn: bool, empty: str) -> None:
    if drawn:
        ax.legend(fontsize=SMALL_PT, loc="best")
    else:
        _note(ax, empty)
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=LABEL_PT)


def pr_curves_figure(runs: Runs) -> Figure:
    """Precision against recall at every horizon t+1..t+P (the curves behind the PR-AUC)."""
    keys, seconds = _horizons(runs)
    colors = run_colors(list(runs))
    fig = Figure(figsize=(3.0 * len(keys), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(keys), sharey=True))
    for ax, key, sec in zip(axes, keys, seconds, strict=True):
        drawn = False
        for label, results in runs.items():
            curves = results.get("pr_curves") or {}
            for kind in GRID_KINDS:
                counts = (curves.get(kind) or {}).get(key)
                if counts is None:
                    continue
                recall, precision = precision_recall(counts)
                auc = ((results.get(kind) or {}).get("steps") or {}).get(key, {}).get("pr_auc")
                tag = f" AUC {auc:.3f}" if isinstance(auc, float) else ""
                ax.plot(
                    recall,
                    precision,
                    _LINESTYLES[kind],
                    color=colors[label],
                    linewidth=1.0,
                    label=f"{label} {kind}{tag}",
                )
                drawn = True
        ax.set_xlim(0.0, 1.0)
        ax.set_ylim(0.0, 1.02)
        ax.set_xlabel("recall", fontsize=TITLE_PT)
        ax.set_title(f"{key} ({sec:.1f} s)", fontsize=FIGURE_TITLE_PT)
        _finish(ax, drawn, "no PR counts in these results")
    axes[0].set_ylabel("precision", fontsize=TITLE_PT)
    return fig


def horizon_figure(runs: Runs) -> Figure:
    """IoU and PR-AUC of the semantic and warped grids against the horizon."""
    keys, seconds = _horizons(runs)
    colors = run_colors(list(runs))
    fig = Figure(figsize=(8.0, 3.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, metric, name in ((axes[0], "iou", "IoU"), (axes[1], "pr_auc", "PR-AUC")):
        drawn = False
        for label, results in runs.items():
            for kind in GRID_KINDS:
                block = results.get(kind)
                if block is None:
                    continue
                values = [block["steps"][k].get(metric) for k in keys]
                y = [np.nan if v is None else float(v) for v in values]
                ax.plot(
                    seconds,
                    y,
                    _LINESTYLES[kind],
                    marker="o",
                    markersize=3,
                    color=colors[label],
                    linewidth=1.0,
                    label=f"{label} {kind}",
                )
                drawn = True
        ax.set_xlabel("horizon (s)", fontsize=TITLE_PT)
        ax.set_ylabel(name, fontsize=TITLE_PT)
        ax.set_xticks(seconds)
        ax.set_ylim(bottom=0.0)
        ax.set_title(f"{name} against the horizon", fontsize=FIGURE_TITLE_PT)
        _finish(ax, drawn, "no semantic or warped grids")
    return fig


def epe_figure(runs: Runs) -> Figure:
    """End-point error of the flow (m) against the horizon: all vehicle cells and moving ones."""
    keys, seconds = _horizons(runs)
    colors = run_colors(list(runs))
    fig = Figure(figsize=(4.5, 3.2), layout="constrained")
    ax = fig.subplots()
    drawn = False
    for label, results in runs.items():
        block = results.get("epe")
        if block is None:
            continue
        for metric, style, what in (
            ("epe_m", "-", "vehicle cells"),
            ("epe_moving_m", ":", "moving"),
        ):
            values = [block["steps"][k].get(metric) for k in keys]
            y = [np.nan if v is None else float(v) for v in values]
            ax.plot(
                seconds,
                y,
                style,
                marker="o",
                markersize=3,
                color=colors[label],
                linewidth=1.0,
                label=f"{label} ({what})",
            )
            drawn = True
    ax.set_xlabel("horizon (s)", fontsize=TITLE_PT)
    ax.set_ylabel("EPE (m)", fontsize=TITLE_PT)
    ax.set_xticks(seconds)
    ax.set_ylim(bottom=0.0)
    ax.set_title("flow end-point error", fontsize=FIGURE_TITLE_PT)
    _finish(ax, drawn, "no flow output in these runs")
    return fig


def retention_figure(runs: Runs) -> Figure:
    """Vehicles retained over the horizon (%), dynamic and static, per run and grid kind."""
    bars: list[tuple[str, str, Mapping[str, Any]]] = []
    for label, results in runs.items():
        for kind, block in (results.get("retention") or {}).items():
            bars.append((label, kind, block))
    colors = run_colors(list(runs))
    fig = Figure(figsize=(max(4.5, 0.9 * len(bars) + 2.0), 3.4), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    for ax, motion in ((axes[0], "dynamic"), (axes[1], "static")):
        x = np.arange(len(bars))
        for i, (label, kind, block) in enumerate(bars):
            entry = block[motion]
            percent = entry.get("percent")
            height = 0.0 if percent is None else float(percent)
            ax.bar(
                i,
                height,
                color=colors[label],
                hatch="" if kind == "semantic" else "//",
                edgecolor="black",
                linewidth=0.5,
            )
            ax.text(
                i,
                height + 1.0,
                f"{entry['retained']}/{entry['total']}",
                ha="center",
                fontsize=SMALL_PT,
            )
        ax.set_xticks(x)
        ax.set_xticklabels([f"{label}\n{kind}" for label, kind, _ in bars], fontsize=SMALL_PT)
        ax.set_ylim(0.0, 105.0)
        ax.set_title(f"{motion} vehicles retained", fontsize=FIGURE_TITLE_PT)
        ax.grid(True, axis="y", alpha=0.3)
        ax.tick_params(labelsize=LABEL_PT)
        if not bars:
            _note(ax, "no retention in these results")
    axes[0].set_ylabel("retained (%)", fontsize=TITLE_PT)
    return fig


#: The report's plots: file stem -> (function, caption).
REPORT_PLOTS = {
    "pr_curves": (
        pr_curves_figure,
        "Precision against recall per horizon (semantic solid, warped dashed).",
    ),
    "iou_auc_horizon": (horizon_figure, "IoU and PR-AUC against the horizon."),
    "retention": (retention_figure, "Vehicles retained over the horizon (warped hatched)."),
    "epe_horizon": (epe_figure, "Flow end-point error against the horizon (moving cells dotted)."),
}
