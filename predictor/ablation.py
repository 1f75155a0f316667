"""The paper's Table I ablation and the baselines on one store, end to end.

Trains the six rows (velocity in / out x semantics only / flow only / both) and PredRNN,
evaluates them and the copy-present floor on one split, and lays the results out like
Tables I and II (:func:`predictor.metrics.comparison_markdown`). Each run lives in its own
run directory under ``out_dir``; a run that already has a checkpoint is resumed (and not
retrained when it already reached the requested steps), so an interrupted ablation
continues where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from predictor.baselines.copy_present import COPY_PRESENT
from predictor.config import TABLE_I_ROWS, preset
from predictor.engine.checkpoint import atomic_write_text, checkpoint_path
from predictor.errors import ConfigError
from predictor.evaluate import EvalConfig, evaluate_on_store
from predictor.metrics import comparison_markdown
from predictor.report import write_ablation_report
from predictor.train import TrainConfig, train_on_store

_OUTPUT_LABELS = {"semantics": "Semantics only", "flow": "Flow only", "both": "Semantics + Flow"}


#: Folder of the HTML report under the ablation's out_dir.
ABLATION_REPORT_DIR = "report"

#: Steps of every ablation run that names neither steps nor epochs (a CPU-sized default).
ABLATION_STEPS = 300


@dataclass(frozen=True, kw_only=True)
class AblationConfig:
    """What to run.

    Attributes:
        size: ``tiny`` (the ``tiny-`` presets, CPU) or ``paper``.
        train: steps/epochs, seed, device of every training run (``resume`` is set per run).
        eval: evaluation settings of every run.
        batch_size: overrides the presets' batch size (None: keep it).
        train_split, eval_split: store splits (None: all).
        baselines: also train PredRNN and evaluate copy-present.
        report: also write the HTML report of all rows (``report/index.html``).
        rows: the presets to train, in order, instead of the Table I rows (and PredRNN
            when ``baselines``); copy-present is still evaluated when ``baselines``.
    """

    size: Literal["tiny", "paper"] = "tiny"
    train: TrainConfig = field(default_factory=lambda: TrainConfig(steps=ABLATION_STEPS))
    eval: EvalConfig = field(default_factory=EvalConfig)
    batch_size: int | None = None
    train_split: str | None = "train"
    eval_split: str | None = "val"
    baselines: bool = True
    report: bool = True
    rows: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.size not in ("tiny", "paper"):
            raise ConfigError(f"size must be 'tiny' or 'paper', got {self.size!r}")
        if self.rows is not None:
            if not self.rows:
                raise ConfigError("rows must name at least one preset, or be None")
            for name in self.rows:
                preset(name)  # raises UnknownPresetError naming the known presets
        if self.batch_size is not None and self.batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1 or None, got {self.batch_size}")


def ablation_presets(size: str, baselines: bool = True) -> list[str]:
    """Preset names in the order of the paper's Table I, then PredRNN."""
    prefix = "tiny-" if size == "tiny" else ""
    names = [f"{prefix}{suffix}" for _, _, suffix in TABLE_I_ROWS]
    if baselines:
        names.append("predrnn-tiny" if size == "tiny" else "predrnn")
    return names


def run_ablation(
    store: Path,
    out_dir: Path,
    config: AblationConfig,
    *,
    on_run: Callable[[str, str], None] | None = None,
) -> dict[str, Any]:
    """Train and evaluate every run; write ``ablation.json``, ``ablation.md`` and (unless
    ``config.report`` is off) the HTML report ``report/index.html`` in out_dir.

    Args:
        store: the store to train and evaluate on.
        out_dir: holds one run directory per preset.
        config: see :class:`AblationConfig`.
        on_run: called with (preset, "train" | "evaluate") before each stage.

    Returns:
        ``{"runs": {label: evaluation report}, "markdown": str, "report": Path of the page or None}``.
    """
    out_dir = Path(out_dir)
    reports: dict[str, dict[str, Any]] = {}
    velocity: list[str] = []
    output: list[str] = []
    run_dirs: dict[str, Path] = {}
    names = (
        list(config.rows)
        if config.rows is not None
        else ablation_presets(config.size, config.baselines)
    )
    for name in names:
        run = preset(name)
        if config.batch_size is not None:
            run = run.with_batch_size(config.batch_size)
        run_dir = out_dir / name
        run_dirs[name] = run_dir
        resume = checkpoint_path(run_dir).exists()
        if on_run is not None:
            on_run(name, "train")
        train_on_store(
            store,
            run,
            run_dir,
            dataclasses.replace(config.train, resume=resume),
            split=config.train_split,
        )
        if on_run is not None:
            on_run(name, "evaluate")
        reports[name] = evaluate_on_store(run_dir, store, config.eval, split=config.eval_split)
        has_velocity = "velocity_u" in run.model.input_channels
        velocity.append("yes" if has_velocity else "")
        mode = getattr(run.model, "output_mode", None)
        output.append(_OUTPUT_LABELS[mode] if mode else "PredRNN (semantic-OGM)")
    if config.baselines:
        if on_run is not None:
            on_run(COPY_PRESENT, "evaluate")
        reports[COPY_PRESENT] = evaluate_on_store(
            COPY_PRESENT, store, config.eval, split=config.eval_split
        )
        velocity.append("")
        output.append("Copy the present grid")
    markdown = comparison_markdown(
        {k: v["metrics"] for k, v in reports.items()},
        columns={"Velocity in": velocity, "Output": output},
    )
    labels = {r["semantics"] for r in reports.values() if r.get("semantics")}
    if labels:
        markdown = f"Semantics input: {', '.join(sorted(labels))}\n\n" + markdown
    atomic_write_text(
        json.dumps(reports, indent=2, allow_nan=False) + "\n", out_dir / "ablation.json"
    )
    atomic_write_text(markdown, out_dir / "ablation.md")
    report = None
    if config.report:
        report = write_ablation_report(
            reports, markdown, out_dir / ABLATION_REPORT_DIR, run_dirs=run_dirs
        )
    return {"runs": reports, "markdown": markdown, "report": report}
