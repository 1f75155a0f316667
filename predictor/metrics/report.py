"""Markdown tables of :class:`~predictor.metrics.MetricSuite` results, laid out like the
paper's Table I (IoU and AUC of the semantic and warped grids) and Table II (vehicles
retained, dynamic and static), with the moving-vehicle metrics
(:mod:`predictor.metrics.moving`) and the Waymo metrics beside them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from predictor.metrics.grids import step_keys

_MISSING = "-"
#: Caption of the moving-vehicle tables (definition in :mod:`predictor.metrics.moving`).
_MOVING_CAPTION = (
    "Moving vehicles (instances dynamic in the window; parked vehicles' cells not scored)"
)


def json_safe(results: Any) -> Any:
    """A deep copy of ``results`` with NaN and infinities replaced by None (strict JSON).

    ``json.dumps`` writes NaN as a bare ``NaN``, which strict parsers reject; the tables
    here print None as "-".
    """
    if isinstance(results, Mapping):
        return {k: json_safe(v) for k, v in results.items()}
    if isinstance(results, list | tuple):
        return [json_safe(v) for v in results]
    if isinstance(results, float) and not math.isfinite(results):
        return None
    return results


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return _MISSING
    value = float(value)
    return "n/a" if math.isnan(value) else f"{value:.{digits}f}"


def _get(results: Mapping[str, Any], section: str, row: str, key: str) -> Any:
    """``results[section][steps|mean][row][key]`` or None when the section is absent."""
    block = results.get(section)
    if block is None:
        return None
    entry = block["mean"] if row == "mean" else block["steps"].get(row)
    return None if entry is None else entry.get(key)


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _two_wheelers(results: Mapping[str, Any], override: bool | None) -> bool:
    if override is not None:
        return override
    settings = results.get("settings") or {}
    if "two_wheelers_as_vehicles" not in settings:
        raise ValueError(
            "results have no settings.two_wheelers_as_vehicles; pass two_wheelers_as_vehicles="
            "True/False to state the ground-truth setting (CONVENTIONS.md §4)"
        )
    return bool(settings["two_wheelers_as_vehicles"])


def _yes_no(flag: bool) -> str:
    return "yes" if flag else "no"


def results_markdown(
    results: Mapping[str, Any],
    *,
    title: str | None = None,
    two_wheelers_as_vehicles: bool | None = None,
) -> str:
    """One run's results as markdown: Table I per step, Waymo metrics, Table II.

    Args:
        results: the dict of :meth:`MetricSuite.compute` (or its JSON round trip).
        title: an optional heading line.
        two_wheelers_as_vehicles: overrides ``results["settings"]``; one of the two must
            say it, since every table states the setting.

    Returns:
        Markdown text ending with a newline.
    """
    settings = results.get("settings") or {}
    p = int(settings.get("num_future_steps", 4))
    step_s = float(settings.get("step_s", 0.5))
    n = int(settings.get("num_thresholds", 100))
    lines: list[str] = []
    if title:
        lines += [f"### {title}", ""]
    lines += [
        f"Two-wheelers counted as vehicles: {_yes_no(_two_wheelers(results, two_wheelers_as_vehicles))}"
        f" · windows: {results.get('num_windows', _MISSING)}"
        f" · IoU at pred > {settings.get('iou_threshold', 0.5)}"
        f" · AUC: Keras PR-AUC, {n} thresholds, interpolation, streaming over the split",
        "",
    ]
    rows_spec = [(k, f"{k} ({(i + 1) * step_s:.1f} s)") for i, k in enumerate(step_keys(p))]
    rows_spec.append(("mean", f"Mean t+1..t+{p}"))

    table1 = [
        [
            label,
            _fmt(_get(results, "semantic", key, "iou")),
            _fmt(_get(results, "warped", key, "iou")),
            _fmt(_get(results, "semantic", key, "pr_auc")),
            _fmt(_get(results, "warped", key, "pr_auc")),
        ]
        for key, label in rows_spec
    ]
    present = results.get("present")
    if present is not None:
        table1.append(
            ["Present t", _fmt(present["iou"]), _MISSING, _fmt(present["pr_auc"]), _MISSING]
        )
    lines += _table(["Horizon", "IoU Sem", "IoU Warped", "AUC Sem", "AUC Warped"], table1)
    lines.append("")
    lines += _moving_table(results.get("moving"), rows_spec, p)

    waymo = [
        [
            label,
            _fmt(_get(results, "semantic", key, "soft_iou")),
            _fmt(_get(results, "warped", key, "soft_iou")),
            _fmt(_get(results, "semantic", key, "pr_auc_batch_mean")),
            _fmt(_get(results, "warped", key, "pr_auc_batch_mean")),
            _fmt(_get(results, "epe", key, "epe_m")),
            _fmt(_get(results, "epe", key, "epe_moving_m")),
            _fmt(_get(results, "flow_grounded", key, "pr_auc")),
            _fmt(_get(results, "flow_grounded", key, "soft_iou")),
        ]
        for key, label in rows_spec
    ]
    source = (results.get("flow_grounded") or {}).get("source")
    lines += _table(
        [
            "Horizon",
            "Soft IoU Sem",
            "Soft IoU Warped",
            "AUC Sem (batch mean)",
            "AUC Warped (batch mean)",
            "EPE (m)",
            "EPE moving (m)",
            "Flow-grounded AUC",
            "Flow-grounded soft IoU",
        ],
        waymo,
    )
    lines.append("")
    if source is not None:
        lines += [
            f"Flow-grounded occupancy: {source} grid x GT(t+k-1) warped by the predicted flow.",
            "",
        ]

    retention = results.get("retention")
    if retention:
        rows = []
        for kind, label in (("semantic", "Semantic"), ("warped", "Warped")):
            r = retention.get(kind)
            if r is None:
                continue
            rows.append(
                [
                    label,
                    _fmt(r["dynamic"]["percent"], 1),
                    f"{r['dynamic']['retained']} / {r['dynamic']['total']}",
                    _fmt(r["static"]["percent"], 1),
                    f"{r['static']['retained']} / {r['static']['total']}",
                ]
            )
        min_cells = settings.get("retention_min_cells", 10)
        prob = settings.get("retention_prob_threshold", 0.3)
        lines += [
            f"Vehicles retained over t+1..t+{p} (lost: < {min_cells} footprint cells with "
            f"pred > {prob})",
            "",
        ]
        lines += _table(
            [
                "Grid",
                "Dynamic retained (%)",
                "Dynamic (retained / total)",
                "Static retained (%)",
                "Static (retained / total)",
            ],
            rows,
        )
        lines.append("")
    return "\n".join(lines)


def _moving_table(
    moving: Mapping[str, Any] | None, rows_spec: list[tuple[str, str]], p: int
) -> list[str]:
    """The per-step moving-vehicle table of :func:`results_markdown` (none when absent)."""
    if moving is None:
        return []
    rows = [
        [
            label,
            _fmt(_get(moving, "semantic", key, "iou")),
            _fmt(_get(moving, "warped", key, "iou")),
            _fmt(_get(moving, "semantic", key, "pr_auc")),
            _fmt(_get(moving, "warped", key, "pr_auc")),
            _fmt(_get(moving, "epe", key, "epe_m")),
        ]
        for key, label in rows_spec
    ]
    present = moving.get("present")
    if present is not None:
        rows.append(
            [
                "Present t",
                _fmt(present["iou"]),
                _MISSING,
                _fmt(present["pr_auc"]),
                _MISSING,
                _MISSING,
            ]
        )
    lines = [
        f"{_MOVING_CAPTION} · dynamic-vehicle cells over t+1..t+{p}: "
        f"{moving.get('num_dynamic_cells', _MISSING)}",
        "",
    ]
    lines += _table(
        [
            "Horizon",
            "IoU Sem",
            "IoU Warped",
            "AUC Sem",
            "AUC Warped",
            "EPE moving-instances (m)",
        ],
        rows,
    )
    lines.append("")
    return lines


def comparison_markdown(
    runs: Mapping[str, Mapping[str, Any]],
    *,
    columns: Mapping[str, Sequence[str]] | None = None,
) -> str:
    """Several runs side by side, one row each: Table I (mean over t+1..t+P), the same for
    the moving vehicles (when any run has them) and Table II.

    Args:
        runs: run label -> results dict of :meth:`MetricSuite.compute`, in row order.
        columns: extra leading columns of Table I, name -> one cell per run in order, e.g.
            ``{"Velocity": ["", "yes"], "Output": ["Semantics only", "Semantics only"]}``
            for the paper's layout.

    Returns:
        Markdown text; the two-wheeler setting is stated once when all runs share it, else
        in a column.
    """
    if not runs:
        raise ValueError("runs is empty: give at least one labelled results dict")
    columns = dict(columns or {})
    for name, cells in columns.items():
        if len(cells) != len(runs):
            raise ValueError(
                f"columns[{name!r}] has {len(cells)} cells for {len(runs)} runs; give one per run"
            )
    flags = {label: _two_wheelers(r, None) for label, r in runs.items()}
    shared = len(set(flags.values())) == 1
    lines: list[str] = []
    if shared:
        lines += [f"Two-wheelers counted as vehicles: {_yes_no(next(iter(flags.values())))}", ""]
    extra = [] if shared else ["Two-wheelers"]
    rows = []
    for i, (label, r) in enumerate(runs.items()):
        rows.append(
            [
                label,
                *(cells[i] for cells in columns.values()),
                *([] if shared else [_yes_no(flags[label])]),
                _fmt(_get(r, "semantic", "mean", "iou")),
                _fmt(_get(r, "warped", "mean", "iou")),
                _fmt(_get(r, "semantic", "mean", "pr_auc")),
                _fmt(_get(r, "warped", "mean", "pr_auc")),
            ]
        )
    lines += _table(
        ["Run", *columns, *extra, "IoU Sem", "IoU Warped", "AUC Sem", "AUC Warped"], rows
    )
    lines.append("")
    if any(r.get("moving") is not None for r in runs.values()):
        moving_rows = []
        for label, r in runs.items():
            moving = r.get("moving") or {}
            moving_rows.append(
                [
                    label,
                    *([] if shared else [_yes_no(flags[label])]),
                    _fmt(_get(moving, "semantic", "mean", "iou")),
                    _fmt(_get(moving, "warped", "mean", "iou")),
                    _fmt(_get(moving, "semantic", "mean", "pr_auc")),
                    _fmt(_get(moving, "warped", "mean", "pr_auc")),
                    _fmt(_get(moving, "epe", "mean", "epe_m")),
                ]
            )
        settings = next(iter(runs.values())).get("settings") or {}
        p = int(settings.get("num_future_steps", 4))
        lines += [f"{_MOVING_CAPTION}, mean over t+1..t+{p}", ""]
        lines += _table(
            [
                "Run",
                *extra,
                "IoU Sem moving",
                "IoU Warped moving",
                "AUC Sem moving",
                "AUC Warped moving",
                "EPE moving-instances (m)",
            ],
            moving_rows,
        )
        lines.append("")
    ret_rows = []
    for label, r in runs.items():
        retention = r.get("retention") or {}
        for kind in ("semantic", "warped"):
            if kind in retention:
                d, s = retention[kind]["dynamic"], retention[kind]["static"]
                ret_rows.append(
                    [
                        f"{label} ({kind})",
                        *([] if shared else [_yes_no(flags[label])]),
                        _fmt(d["percent"], 1),
                        f"{d['retained']} / {d['total']}",
                        _fmt(s["percent"], 1),
                        f"{s['retained']} / {s['total']}",
                    ]
                )
    if ret_rows:
        lines += _table(
            ["Run", *extra, "Dynamic retained (%)", "Dynamic", "Static retained (%)", "Static"],
            ret_rows,
        )
        lines.append("")
    return "\n".join(lines)
