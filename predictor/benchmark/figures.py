"""The benchmark's learning curves as a figure: one panel per store (semantics source), val
IoU (solid) and val IoU on moving vehicles (dashed) against training steps for each row and
grid, the mean over seeds with the seeds' range as a band, copy-present as a level."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from dogm_pipeline.render.style import LABEL_PT, SMALL_PT, TITLE_PT
from predictor.report.plots import run_colors

_KIND_SHORT = {"semantic": "Sem", "warped": "Warped"}


def _series(points: Mapping[int, Mapping[int, dict[str, float]]], steps: list[int], key: str):  # type: ignore[no-untyped-def]
    """(steps done, mean, min, max) over seeds of one scalar."""
    xs, mean, lo, hi = [], [], [], []
    for n in steps:
        values = [s[key] for s in points.get(n, {}).values() if not math.isnan(s[key])]
        if values:
            xs.append(n)
            mean.append(float(np.mean(values)))
            lo.append(min(values))
            hi.append(max(values))
    return xs, mean, lo, hi


def learning_curves_figure(data: Mapping[str, Any], steps: list[int], rows: list[str]) -> Figure:
    """The figure of :func:`predictor.benchmark.summary.collect`'s ``data``."""
    stores = list(data)
    fig = Figure(figsize=(4.2 * max(1, len(stores)), 3.6), layout="constrained")
    axes = fig.subplots(1, max(1, len(stores)), squeeze=False)[0]
    # one colour per (row, grid) that some store has: a row without a warped grid takes none
    labels = [
        f"{row} {short}"
        for row in rows
        for kind, short in _KIND_SHORT.items()
        if any(data[s]["points"].get(row, {}).get(kind) for s in stores)
    ]
    colors = run_colors(labels)
    for ax, semantics in zip(axes, stores, strict=False):
        entry = data[semantics]
        for row in rows:
            for kind, short in _KIND_SHORT.items():
                points = entry["points"].get(row, {}).get(kind, {})
                if not points:
                    continue
                color = colors[f"{row} {short}"]
                for key, style in (("iou", "-"), ("iou_moving", "--")):
                    xs, mean, lo, hi = _series(points, steps, key)
                    if not xs:
                        continue
                    label = f"{row} {short}" if key == "iou" else None
                    ax.plot(xs, mean, style, color=color, marker="o", markersize=3, label=label)
                    ax.fill_between(xs, lo, hi, color=color, alpha=0.15, linewidth=0)
        copy = (entry.get("copy") or {}).get("semantic") or {}
        for key, style in (("iou", "-"), ("iou_moving", "--")):
            value = copy.get(key, math.nan)
            if not math.isnan(value):
                label = "copy-present" if key == "iou" else None
                ax.axhline(value, color="0.4", linestyle=style, linewidth=1.0, label=label)
        ax.set_title(f"semantics {semantics}", fontsize=TITLE_PT)
        ax.set_xlabel("training steps", fontsize=LABEL_PT)
        ax.set_ylabel("val IoU (solid: all vehicles, dashed: moving)", fontsize=LABEL_PT)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=LABEL_PT)
        ax.legend(fontsize=SMALL_PT, loc="best")
    return fig
