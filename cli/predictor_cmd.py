"""Predictor commands: ``dogm train``, ``dogm evaluate``, ``dogm ablation``, ``dogm bench train``."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from cli.common import console, err_console, handle_errors
from data_schemas import v1


def _split(value: str) -> str | None:
    return None if value == "all" else value


@handle_errors
def train_cmd(
    store: Path = typer.Argument(..., help="dogm-flow store (zarr v3) made by dogm preprocess."),
    preset: str = typer.Option(
        "tiny",
        "--preset",
        help="paper, tiny, a Table I row (sem|flow|both)-(vel|novel), its tiny- variant, "
        "predrnn or predrnn-tiny.",
    ),
    out: Path = typer.Option(..., "--out", help="Run directory (checkpoint, run.json, logs)."),
    steps: int | None = typer.Option(None, "--steps", help="Optimiser steps in total."),
    epochs: int | None = typer.Option(None, "--epochs", help="Passes over the split in total."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out."),
    seed: int = typer.Option(0, "--seed", help="Seed of weights, data order and CVAE noise."),
    batch_size: int | None = typer.Option(
        None, "--batch-size", help="Windows per step and process (default: the preset's)."
    ),
    checkpoint_every: int = typer.Option(500, "--checkpoint-every", help="Steps per checkpoint."),
    workers: int = typer.Option(0, "--workers", help="DataLoader worker processes."),
    split: str = typer.Option("train", "--split", help="Store split to train on, or 'all'."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:i]."),
    no_tensorboard: bool = typer.Option(False, "--no-tensorboard", help="Write no event files."),
    image_every: int = typer.Option(
        200,
        "--image-every",
        help="Steps between TensorBoard images of a fixed val window, truth against "
        "prediction (0: none).",
    ),
) -> None:
    """Train a preset on a store (DDP when launched with torchrun)."""
    from predictor.config import preset as get_preset
    from predictor.train import TrainConfig, train_on_store

    run = get_preset(preset)
    if batch_size is not None:
        run = run.with_batch_size(batch_size)
    config = TrainConfig(
        steps=steps,
        epochs=epochs,
        seed=seed,
        checkpoint_every=checkpoint_every,
        workers=workers,
        device=device,
        tensorboard=not no_tensorboard,
        image_every=image_every,
        resume=resume,
    )
    every = max(1, (config.steps or 100) // 20)

    def on_step(step: int, total: int, terms) -> None:  # type: ignore[no-untyped-def]
        if step % every == 0 or step == total:
            s = terms.scalars()
            err_console.print(
                f"step {step}/{total}  loss {s['total']:.4f}  (present {s['present_bce']:.4f}"
                f"  future {s['future_bce']:.4f}  warped {s['warped_bce']:.4f}"
                f"  flow {s['flow_l1']:.4f}  kl {s['kl']:.4f})",
                highlight=False,
            )

    result = train_on_store(store, run, out, config, split=_split(split), on_step=on_step)
    console.print(
        f"trained {run.preset} to step {result.steps} at {result.samples_per_s:.2f} windows/s; "
        f"checkpoint {result.checkpoint}",
        highlight=False,
    )


@handle_errors
def evaluate_cmd(
    run: str = typer.Argument(..., help="Run directory of dogm train, or 'copy-present'."),
    store: Path = typer.Argument(..., help="dogm-flow store to evaluate on."),
    split: str = typer.Option("val", "--split", help="Store split, or 'all'."),
    samples: int = typer.Option(
        0, "--samples", help="K futures from the present distribution (>= 2: multimodal)."
    ),
    batch_size: int = typer.Option(4, "--batch-size", help="Windows per forward pass."),
    max_windows: int | None = typer.Option(None, "--max-windows", help="Only the first N."),
    workers: int = typer.Option(0, "--workers", help="DataLoader worker processes."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:i]."),
    seed: int = typer.Option(0, "--seed", help="Seed of the multimodal samples."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as one JSON object."),
    out: Path | None = typer.Option(None, "--out", help="Also write the JSON results here."),
    report_dir: Path | None = typer.Option(
        None, "--report", help="Also write an HTML report (plots, tables, config) in this folder."
    ),
) -> None:
    """Every metric of CONVENTIONS.md §6, per step and mean, as a Table I/II-like report."""
    from predictor.engine.checkpoint import atomic_write_text
    from predictor.evaluate import EvalConfig, evaluate_on_store, report_markdown

    config = EvalConfig(
        samples=samples,
        batch_size=batch_size,
        workers=workers,
        device=device,
        seed=seed,
        max_windows=max_windows,
    )
    report = evaluate_on_store(run, store, config, split=_split(split))
    text = json.dumps(report, indent=2, allow_nan=False)
    if out is not None:
        atomic_write_text(text + "\n", out)
    if as_json:
        typer.echo(text)
    else:
        typer.echo(report_markdown(report))
    if report_dir is not None:
        from predictor.report import write_evaluation_report

        page = write_evaluation_report(report, run, report_dir)
        err_console.print(f"report: open {page} in a browser", highlight=False)


@handle_errors
def bench_train_cmd(
    preset: str = typer.Option("paper", "--preset", help="Preset to time."),
    batch_size: int | None = typer.Option(
        None,
        "--batch-size",
        help="Windows per step (default: the preset's; 2 for paper-size presets on CPU).",
    ),
    steps: int = typer.Option(3, "--steps", help="Timed steps (after one warm-up step)."),
    grid: int = typer.Option(
        v1.GRID_CELLS, "--grid", help="Grid cells per side of the random windows."
    ),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:i]."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Training windows/s and peak memory of a preset, on random tensors of store shapes."""
    from predictor.bench_train import BenchTrainConfig, bench_train, default_batch_size
    from predictor.config import preset as get_preset

    run = get_preset(preset)
    run = run.with_batch_size(batch_size or default_batch_size(run, device))
    config = BenchTrainConfig(steps=steps, grid_cells=grid, device=device)
    report = bench_train(run, config)
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    cuda = f", peak CUDA {report['peak_cuda_mb']:.0f} MB" if report["peak_cuda_mb"] else ""
    console.print(
        f"bench train {report['preset']} on {report['device']} ({report['torch_threads']} "
        f"threads): batch {report['batch_size']} at {report['grid_cells']}^2, "
        f"{report['parameters'] / 1e6:.2f} M parameters: {report['windows_per_s']:.2f} windows/s "
        f"({report['s_per_step']:.2f} s/step), peak RSS {report['peak_rss_mb']:.0f} MB{cuda}; "
        f"paper: ~{report['paper_windows_per_s_per_v100']:.1f} windows/s per V100",
        highlight=False,
    )


@handle_errors
def ablation_cmd(
    store: Path = typer.Argument(..., help="dogm-flow store to train and evaluate on."),
    out: Path = typer.Option(..., "--out", help="Directory of the runs and the tables."),
    size: str = typer.Option("tiny", "--size", help="tiny (CPU) or paper."),
    steps: int | None = typer.Option(None, "--steps", help="Steps per run (default 300)."),
    epochs: int | None = typer.Option(None, "--epochs", help="Epochs per run."),
    batch_size: int | None = typer.Option(None, "--batch-size", help="Overrides the presets'."),
    seed: int = typer.Option(0, "--seed", help="Seed of every run."),
    train_split: str = typer.Option("train", "--train-split", help="Split to train on, or 'all'."),
    eval_split: str = typer.Option("val", "--eval-split", help="Split to evaluate on, or 'all'."),
    max_windows: int | None = typer.Option(None, "--max-windows", help="Evaluate the first N."),
    workers: int = typer.Option(0, "--workers", help="DataLoader worker processes."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:i]."),
    no_baselines: bool = typer.Option(
        False, "--no-baselines", help="Skip PredRNN and copy-present."
    ),
    report: bool = typer.Option(
        True, "--report/--no-report", help="Write the HTML report of all rows (OUT/report/)."
    ),
) -> None:
    """Table I: the six ablation rows, PredRNN and copy-present, trained and evaluated."""
    from predictor.ablation import ABLATION_STEPS, AblationConfig, run_ablation
    from predictor.evaluate import EvalConfig
    from predictor.train import TrainConfig

    if steps is None and epochs is None:
        steps = ABLATION_STEPS
    config = AblationConfig(
        size=size,  # type: ignore[arg-type]
        train=TrainConfig(steps=steps, epochs=epochs, seed=seed, workers=workers, device=device),
        eval=EvalConfig(max_windows=max_windows, workers=workers, device=device),
        batch_size=batch_size,
        train_split=_split(train_split),
        eval_split=_split(eval_split),
        baselines=not no_baselines,
        report=report,
    )

    def on_run(name: str, stage: str) -> None:
        err_console.print(f"{stage} {name}", highlight=False)

    result = run_ablation(store, out, config, on_run=on_run)
    typer.echo(result["markdown"])
    where = f"; report: open {result['report']} in a browser" if result["report"] else ""
    console.print(
        f"results in {out / 'ablation.json'} and {out / 'ablation.md'}{where}", highlight=False
    )


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    app.command("train")(train_cmd)
    app.command("ablation")(ablation_cmd)
    app.command("evaluate")(evaluate_cmd)
    bench_app.command("train")(bench_train_cmd)
