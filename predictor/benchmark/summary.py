"""The benchmark's tables from its curve points: mean and spread over seeds per row and
store, the gain over copy-present, the learning curves, and the effects of velocity input
and of the semantics source on the moving-vehicle metrics (paired by seed).

Every number is read from the evaluation reports the runs wrote; nothing is recomputed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from predictor.baselines.copy_present import COPY_PRESENT
from predictor.benchmark.config import BenchmarkConfig, BenchmarkLayout, read_manifest
from predictor.engine.checkpoint import atomic_write_text
from predictor.metrics import json_safe

#: (key, label, higher is better) of each scalar read per grid kind.
METRICS: tuple[tuple[str, str, bool], ...] = (
    ("iou", "IoU", True),
    ("auc", "AUC", True),
    ("iou_moving", "IoU moving", True),
    ("auc_moving", "AUC moving", True),
    ("epe_moving_m", "EPE moving (m)", False),
    ("retained_dynamic", "Dynamic retained (%)", True),
)
#: The bars of issue 19 for the best flow-guided row against copy-present.
BARS = {"iou": 0.15, "auc": 0.35, "iou_moving": 0.25}
#: A learning curve whose last step added less IoU than this is called a plateau.
PLATEAU_IOU = 0.01
_KIND_LABEL = {"semantic": "Sem", "warped": "Warped"}


def _mean(block: Mapping[str, Any] | None, key: str) -> float:
    if not block:
        return math.nan
    value = block.get("mean", {}).get(key)
    return math.nan if value is None else float(value)


def grid_scalars(metrics: Mapping[str, Any], kind: str) -> dict[str, float] | None:
    """The scalars of :data:`METRICS` of one grid kind of an evaluation, None when the run
    has no such grid (a flow-only run has no semantic grids)."""
    if not metrics.get(kind):
        return None
    moving = metrics.get("moving") or {}
    retention = (metrics.get("retention") or {}).get(kind) or {}
    dynamic = retention.get("dynamic") or {}
    epe = _mean(moving.get("epe"), "epe_m") if metrics.get("epe") else math.nan
    percent = dynamic.get("percent")
    return {
        "iou": _mean(metrics[kind], "iou"),
        "auc": _mean(metrics[kind], "pr_auc"),
        "iou_moving": _mean(moving.get(kind), "iou"),
        "auc_moving": _mean(moving.get(kind), "pr_auc"),
        "epe_moving_m": epe,
        "retained_dynamic": math.nan if percent is None else float(percent),
    }


@dataclass(frozen=True)
class Spread:
    """Mean, sample standard deviation and count of one metric over seeds."""

    mean: float
    std: float
    n: int

    @staticmethod
    def of(values: Sequence[float]) -> Spread:
        v = np.asarray([x for x in values if not math.isnan(x)], float)
        if v.size == 0:
            return Spread(math.nan, math.nan, 0)
        std = float(v.std(ddof=1)) if v.size > 1 else math.nan
        return Spread(float(v.mean()), std, int(v.size))

    def text(self, digits: int = 3) -> str:
        if self.n == 0:
            return "-"
        if math.isnan(self.std):
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} ± {self.std:.{digits}f}"

    def to_dict(self) -> dict[str, float | int]:
        return {"mean": self.mean, "std": self.std, "n": self.n}


def _load(path: Any) -> dict[str, Any] | None:
    return dict(json.loads(path.read_text())) if path.is_file() else None


def collect(layout: BenchmarkLayout, config: BenchmarkConfig) -> dict[str, Any]:
    """Every finished point: ``{semantics: {"copy": scalars by kind, "points": {row: {kind:
    {steps: [scalars per seed]}}}, "seconds": {row: [train seconds per seed]}}}``."""
    out: dict[str, Any] = {}
    for semantics in config.semantics:
        copy = _load(layout.copy_present(semantics))
        entry: dict[str, Any] = {
            "copy": None
            if copy is None
            else {k: grid_scalars(copy["metrics"], k) for k in _KIND_LABEL},
            "points": {},
            "seconds": {},
        }
        for seed in config.seed_list:
            for steps in config.steps:
                point = _load(layout.curve_point(semantics, seed, steps))
                if point is None:
                    continue
                for row, report in point["runs"].items():
                    for kind in _KIND_LABEL:
                        s = grid_scalars(report["metrics"], kind)
                        if s is None:
                            continue
                        per_seed = entry["points"].setdefault(row, {}).setdefault(kind, {})
                        per_seed.setdefault(steps, {})[seed] = s
                    trained = point.get("seconds", {}).get(f"{row} train")
                    if trained is not None:
                        entry["seconds"].setdefault(row, {}).setdefault(seed, 0.0)
                        entry["seconds"][row][seed] += float(trained)
        out[semantics] = entry
    return out


def _final(
    points: Mapping[int, Mapping[int, dict[str, float]]], steps: int
) -> dict[int, dict[str, float]]:
    return dict(points.get(steps, {}))


def _spreads(per_seed: Mapping[int, dict[str, float]]) -> dict[str, Spread]:
    return {key: Spread.of([s[key] for s in per_seed.values()]) for key, _, _ in METRICS}


def _copy_value(copy: Mapping[str, Any] | None, kind: str, key: str) -> float:
    if not copy:
        return math.nan
    scalars = copy.get(kind) or copy.get("semantic") or {}
    return float(scalars.get(key, math.nan))


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def _fmt(value: float, digits: int = 3, sign: bool = False) -> str:
    if math.isnan(value):
        return "-"
    return f"{value:+.{digits}f}" if sign else f"{value:.{digits}f}"


def _is_flow_row(row: str, kind: str) -> bool:
    return kind == "warped" or "both" in row


def summarise(layout: BenchmarkLayout, config: BenchmarkConfig) -> dict[str, Any]:
    """The tables as data (JSON) and markdown; see the module docstring."""
    data = collect(layout, config)
    final = config.steps[-1]
    rows_out: list[dict[str, Any]] = []
    main_rows: list[list[str]] = []
    for semantics, entry in data.items():
        copy = entry["copy"]
        for row in config.row_presets:
            for kind in _KIND_LABEL:
                per_seed = _final(entry["points"].get(row, {}).get(kind, {}), final)
                if not per_seed:
                    continue
                spreads = _spreads(per_seed)
                gains = {
                    key: Spread.of(
                        [s[key] - _copy_value(copy, kind, key) for s in per_seed.values()]
                    )
                    for key in BARS
                }
                rows_out.append(
                    {
                        "semantics": semantics,
                        "row": row,
                        "grid": kind,
                        "steps": final,
                        "seeds": sorted(per_seed),
                        "metrics": {k: v.to_dict() for k, v in spreads.items()},
                        "gain_over_copy_present": {k: v.to_dict() for k, v in gains.items()},
                    }
                )
                main_rows.append(
                    [
                        semantics,
                        row,
                        _KIND_LABEL[kind],
                        *(
                            spreads[key].text(1 if key == "retained_dynamic" else 3)
                            for key, _, _ in METRICS
                        ),
                        *(gains[key].text() for key in BARS),
                    ]
                )
        if copy:
            cp = copy.get("semantic") or {}
            main_rows.append(
                [
                    semantics,
                    COPY_PRESENT,
                    "Sem",
                    *(
                        _fmt(float(cp.get(key, math.nan)), 1 if key == "retained_dynamic" else 3)
                        for key, _, _ in METRICS
                    ),
                    "0",
                    "0",
                    "0",
                ]
            )
    lines = [
        f"# Forecasting benchmark ({config.size} presets, {final} steps)",
        "",
        f"World: {config.scenes} synthetic scenes of {config.seconds:g} s with cameras (seed "
        f"{config.world_seed}), train on {config.train_scenes}, evaluated on the "
        f"{config.val_scenes} held-out val scenes; training seeds "
        f"{config.first_seed}..{config.seed_list[-1]}; "
        "mean ± sample standard deviation over seeds. Metrics: mean over t+1..t+4; "
        "moving = instances dynamic in the window (mean GT speed >= 0.5 m/s), parked "
        "vehicles' cells not scored (docs/predictor.md). Gains: row minus copy-present on "
        "the same store and grid.",
        "",
    ]
    header = ["Semantics", "Row", "Grid", *(label for _, label, _ in METRICS)]
    header += ["ΔIoU vs copy", "ΔAUC vs copy", "ΔIoU moving vs copy"]
    lines += _table(header, main_rows) + [""]
    bars = _bars(data, rows_out, config)
    lines += bars["lines"]
    curves = _curves(data, config)
    lines += curves["lines"]
    effects = _effects(data, config)
    lines += effects["lines"]
    seconds = _training_seconds(data)
    lines += seconds["lines"]
    return {
        "config": config.to_dict(),
        "rows": rows_out,
        "bars": bars["data"],
        "curves": curves["data"],
        "effects": effects["data"],
        "train_seconds": seconds["data"],
        "markdown": "\n".join(lines) + "\n",
    }


def _bars(
    data: Mapping[str, Any], rows: list[dict[str, Any]], config: BenchmarkConfig
) -> dict[str, Any]:
    """Every flow-guided row (a warped grid, or a ``both`` row) against the floor of copying
    the present: the ``gt`` store's copy-present (the true present grid) when the benchmark
    has that store, else the row's own store's; the best row on IoU against :data:`BARS`."""
    flow = [r for r in rows if _is_flow_row(r["row"], r["grid"])]
    if not flow:
        return {"data": None, "lines": []}
    reference = "gt" if data.get("gt", {}).get("copy") else None
    final = config.steps[-1]
    table: list[list[str]] = []
    scored: list[dict[str, Any]] = []
    for r in flow:
        store = reference or r["semantics"]
        copy = data[store]["copy"]
        per_seed = _final(data[r["semantics"]]["points"][r["row"]][r["grid"]], final)
        gains = {
            key: Spread.of([s[key] - _copy_value(copy, "semantic", key) for s in per_seed.values()])
            for key in BARS
        }
        scored.append({**r, "reference": store, "gain": {k: v.to_dict() for k, v in gains.items()}})
        table.append(
            [r["semantics"], r["row"], _KIND_LABEL[r["grid"]], *(gains[k].text() for k in BARS)]
        )
    best = max(scored, key=lambda r: _nan_low(r["gain"]["iou"]["mean"]))
    met = {k: _nan_low(best["gain"][k]["mean"]) >= bar for k, bar in BARS.items()}
    what = (
        "copy-present of the gt store (the true present grid copied)"
        if reference
        else "copy-present of the row's own store"
    )
    lines = [
        f"## Flow-guided rows against copying the present ({final} steps)",
        "",
        f"Reference: {what}.",
        "",
        *_table(["Semantics", "Row", "Grid", "ΔIoU", "ΔAUC", "ΔIoU moving"], table),
        "",
        f"Best on ΔIoU: {best['row']} ({_KIND_LABEL[best['grid']]}, semantics "
        f"{best['semantics']}): "
        + ", ".join(
            f"{label} {best['gain'][k]['mean']:+.3f} (bar +{bar:.2f}: "
            f"{'met' if met[k] else 'not met'})"
            for k, label, bar in (
                ("iou", "IoU", BARS["iou"]),
                ("auc", "AUC", BARS["auc"]),
                ("iou_moving", "IoU moving", BARS["iou_moving"]),
            )
        ),
        "",
    ]
    return {
        "data": {"reference": what, "rows": scored, "best": best, "met": met, "bars": BARS},
        "lines": lines,
    }


def _nan_low(value: float) -> float:
    return -math.inf if value is None or math.isnan(value) else value


def _curves(data: Mapping[str, Any], config: BenchmarkConfig) -> dict[str, Any]:
    """IoU and moving IoU (mean over seeds) at each step count; plateau when the last
    interval added less than :data:`PLATEAU_IOU` IoU."""
    header = ["Semantics", "Row", "Grid", *(f"{s} steps" for s in config.steps), "Plateau"]
    rows: list[list[str]] = []
    out: list[dict[str, Any]] = []
    for semantics, entry in data.items():
        for row in config.row_presets:
            for kind in _KIND_LABEL:
                points = entry["points"].get(row, {}).get(kind, {})
                if not points:
                    continue
                iou = [
                    Spread.of([s["iou"] for s in points.get(n, {}).values()]) for n in config.steps
                ]
                mov = [
                    Spread.of([s["iou_moving"] for s in points.get(n, {}).values()])
                    for n in config.steps
                ]
                done = [v.mean for v in iou if v.n]
                delta = done[-1] - done[-2] if len(done) >= 2 else math.nan
                plateau = (
                    "-"
                    if math.isnan(delta)
                    else f"{'yes' if delta < PLATEAU_IOU else 'no'} ({delta:+.3f})"
                )
                rows.append(
                    [semantics, row, _KIND_LABEL[kind]]
                    + [f"{_fmt(a.mean)} / {_fmt(m.mean)}" for a, m in zip(iou, mov, strict=True)]
                    + [plateau]
                )
                out.append(
                    {
                        "semantics": semantics,
                        "row": row,
                        "grid": kind,
                        "steps": list(config.steps),
                        "iou": [v.mean for v in iou],
                        "iou_moving": [v.mean for v in mov],
                        "last_interval_iou_gain": delta,
                    }
                )
    if not rows:
        return {"data": [], "lines": []}
    lines = [
        "## Learning curves (val IoU / val IoU moving, mean over seeds)",
        "",
        f"Plateau: the last interval added less than {PLATEAU_IOU} IoU.",
        "",
        *_table(header, rows),
        "",
    ]
    return {"data": out, "lines": lines}


def _paired(
    a: Mapping[int, dict[str, float]], b: Mapping[int, dict[str, float]], key: str
) -> Spread:
    return Spread.of([a[s][key] - b[s][key] for s in sorted(set(a) & set(b))])


def _effects(data: Mapping[str, Any], config: BenchmarkConfig) -> dict[str, Any]:
    """Velocity (``X-vel`` minus ``X-novel``) and semantics source (minus ``none``) on the
    moving-vehicle metrics at the final step count, paired by seed."""
    final = config.steps[-1]
    keys = ("iou_moving", "auc_moving", "epe_moving_m")
    header = ["Effect", "Semantics", "Row", "Grid", "ΔIoU moving", "ΔAUC moving", "ΔEPE moving (m)"]
    rows: list[list[str]] = []
    out: list[dict[str, Any]] = []

    def add(effect: str, semantics: str, row: str, kind: str, a: Any, b: Any) -> None:
        spreads = {k: _paired(a, b, k) for k in keys}
        if not any(s.n for s in spreads.values()):
            return
        rows.append([effect, semantics, row, _KIND_LABEL[kind], *(spreads[k].text() for k in keys)])
        out.append(
            {
                "effect": effect,
                "semantics": semantics,
                "row": row,
                "grid": kind,
                **{k: v.to_dict() for k, v in spreads.items()},
            }
        )

    for semantics, entry in data.items():
        for row in config.row_presets:
            if not row.endswith("-vel"):
                continue
            other = row[: -len("-vel")] + "-novel"
            for kind in _KIND_LABEL:
                a = _final(entry["points"].get(row, {}).get(kind, {}), final)
                b = _final(entry["points"].get(other, {}).get(kind, {}), final)
                if a and b:
                    add("velocity in", semantics, f"{row} - {other}", kind, a, b)
    if "none" in data:
        for semantics in (s for s in data if s != "none"):
            for row in config.row_presets:
                for kind in _KIND_LABEL:
                    a = _final(data[semantics]["points"].get(row, {}).get(kind, {}), final)
                    b = _final(data["none"]["points"].get(row, {}).get(kind, {}), final)
                    if a and b:
                        add(f"semantics {semantics} - none", semantics, row, kind, a, b)
    if not rows:
        return {"data": [], "lines": []}
    lines = [
        f"## Effects on moving vehicles ({final} steps; paired by seed, mean ± std)",
        "",
        *_table(header, rows),
        "",
    ]
    return {"data": out, "lines": lines}


def _training_seconds(data: Mapping[str, Any]) -> dict[str, Any]:
    rows: list[list[str]] = []
    out: dict[str, dict[str, float]] = {}
    for semantics, entry in data.items():
        for row, per_seed in entry["seconds"].items():
            spread = Spread.of(list(per_seed.values()))
            out.setdefault(semantics, {})[row] = spread.mean
            rows.append([semantics, row, spread.text(0), str(spread.n)])
    if not rows:
        return {"data": out, "lines": []}
    lines = [
        "## Training wall time per run (s, all points summed)",
        "",
        *_table(["Semantics", "Row", "Seconds", "Seeds"], rows),
        "",
    ]
    return {"data": out, "lines": lines}


def write_report(layout: BenchmarkLayout, config: BenchmarkConfig) -> dict[str, Any]:
    """Write ``benchmark.md`` and ``benchmark-results.json`` (with the manifest's stage
    times); returns the summary."""
    summary = summarise(layout, config)
    manifest = read_manifest(layout) or {}
    stages = manifest.get("stages", {})
    extra = []
    if stages:
        extra = ["## Stages", ""]
        for name, info in stages.items():
            seconds = info.get("seconds") if isinstance(info, dict) else None
            detail = f"{seconds:.0f} s" if isinstance(seconds, int | float) else ""
            if name == "camera" and isinstance(info, dict):
                detail = (
                    f"val IoU {info.get('iou', math.nan):.3f}, {info.get('train_seconds', 0):.0f} s"
                )
            extra.append(f"- {name}: {detail}")
        extra.append("")
    figure = _write_curves_figure(layout, config)
    if figure is not None:
        extra += [f"Learning curves: [{figure.name}]({figure.name})", ""]
    summary["markdown"] += "\n".join(extra)
    summary["stages"] = stages
    atomic_write_text(summary["markdown"], layout.markdown)
    text = json.dumps(json_safe({k: v for k, v in summary.items() if k != "markdown"}), indent=2)
    atomic_write_text(text + "\n", layout.results)
    return summary


def _write_curves_figure(layout: BenchmarkLayout, config: BenchmarkConfig) -> Path | None:
    """``learning-curves.png`` of the points done (None when there are none)."""
    from dogm_pipeline.render.animation import save_png
    from predictor.benchmark.figures import learning_curves_figure

    data = collect(layout, config)
    if not any(entry["points"] for entry in data.values()):
        return None
    fig = learning_curves_figure(data, list(config.steps), list(config.row_presets))
    return save_png(fig, layout.root / "learning-curves.png")
