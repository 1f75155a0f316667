"""Camera semantics commands: ``dogm lss train``, ``dogm lss evaluate``, ``dogm bench lss``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import typer

from cli.common import console, err_console, handle_errors

lss_app = typer.Typer(
    help="The camera semantics network (Lift-Splat-Shoot): train, evaluate.",
    no_args_is_help=True,
)


def _split(value: str) -> str | None:
    return None if value in ("all", "none") else value


@handle_errors
def train_cmd(
    dataroot: Path = typer.Argument(..., help="nuScenes dataroot with the six cameras."),
    version: str = typer.Option(..., "--version", help="Table folder, e.g. v1.0-trainval."),
    out: Path = typer.Option(..., "--out", help="Run directory (checkpoint, run.json, logs)."),
    preset: str = typer.Option("tiny", "--preset", help="lss (the paper's) or tiny (CPU)."),
    steps: int | None = typer.Option(None, "--steps", help="Optimiser steps in total."),
    epochs: int | None = typer.Option(None, "--epochs", help="Passes over the split in total."),
    batch_size: int | None = typer.Option(
        None, "--batch-size", help="Keyframes per step and process (default: the preset's)."
    ),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:i]."),
    backbone_weights: Path | None = typer.Option(
        None, "--backbone-weights", help="Local EfficientNet-B0 weights (.pth) for the lss trunk."
    ),
    split: str = typer.Option("train", "--split", help="Split to train on, or 'all'."),
    val_split: str = typer.Option(
        "val", "--val-split", help="Split validated at the end (validation.json), or 'none'."
    ),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out."),
    seed: int = typer.Option(0, "--seed", help="Seed of weights, data order and augmentation."),
    checkpoint_every: int = typer.Option(500, "--checkpoint-every", help="Steps per checkpoint."),
    max_keyframes: int | None = typer.Option(
        None, "--max-keyframes", help="Train on the first N keyframes of the split only."
    ),
    workers: int = typer.Option(
        0, "--workers", help="DataLoader worker processes decoding the images (0: in process)."
    ),
    min_visibility: int | None = typer.Option(
        None,
        "--min-visibility",
        help="Lowest nuScenes visibility level (1-4) of a box in the targets: 1 every box "
        "(LSS, the presets'), 2 FIERY's filter (boxes under 40 % visible are background).",
    ),
    no_tensorboard: bool = typer.Option(False, "--no-tensorboard", help="Write no event files."),
) -> None:
    """Train the camera model on a split (DDP when launched with torchrun)."""
    from dogm_pipeline.semantics.camera import camera_preset, train_on_dataroot
    from predictor.engine import TrainConfig

    run = camera_preset(preset)
    if batch_size is not None:
        run = run.with_batch_size(batch_size)
    if backbone_weights is not None:
        run = dataclasses.replace(run, backbone_weights=str(backbone_weights.resolve()))
    if min_visibility is not None:
        run = dataclasses.replace(run, min_visibility=min_visibility)
    config = TrainConfig(
        steps=steps,
        epochs=epochs,
        seed=seed,
        checkpoint_every=checkpoint_every,
        workers=workers,
        device=device,
        tensorboard=not no_tensorboard,
        resume=resume,
        image_every=max(1, checkpoint_every // 2),
    )
    every = max(1, (config.steps or 100) // 20)

    def on_step(step: int, total: int, terms) -> None:  # type: ignore[no-untyped-def]
        if step % every == 0 or step == total:
            s = terms.scalars()
            err_console.print(
                f"step {step}/{total}  bce {s['bce']:.4f}  batch IoU {s['batch_iou']:.3f}",
                highlight=False,
            )

    result, report = train_on_dataroot(
        dataroot,
        version,
        run,
        out,
        config,
        split=_split(split),
        val_split=None if val_split == "none" else val_split,
        max_keyframes=max_keyframes,
        on_step=on_step,
    )
    console.print(
        f"trained {run.preset} to step {result.steps} at {result.samples_per_s:.2f} keyframes/s; "
        f"checkpoint {result.checkpoint}",
        highlight=False,
    )
    if report is not None:
        console.print(
            f"validation ({report['split']}, {report['keyframes']} keyframes): vehicle IoU "
            f"{_fmt(report['iou'])}",
            highlight=False,
        )


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4f}"


@handle_errors
def evaluate_cmd(
    run: Path = typer.Argument(..., help="Run directory of dogm lss train."),
    dataroot: Path = typer.Argument(..., help="nuScenes dataroot with the six cameras."),
    version: str = typer.Option(..., "--version", help="Table folder."),
    split: str = typer.Option("val", "--split", help="Split to evaluate on, or 'all'."),
    batch_size: int = typer.Option(4, "--batch-size", help="Keyframes per forward pass."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:i]."),
    max_keyframes: int | None = typer.Option(None, "--max-keyframes", help="Only the first N."),
    pictures: int = typer.Option(4, "--pictures", help="Keyframes drawn as pictures."),
    pictures_dir: Path | None = typer.Option(
        None, "--pictures-dir", help="Where the pictures go (default RUN/pictures-SPLIT)."
    ),
    min_visibility: int | None = typer.Option(
        None,
        "--min-visibility",
        help="Score against targets of this visibility convention (1 LSS, 2 FIERY) instead "
        "of the run's own.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the results as one JSON object."),
    out: Path | None = typer.Option(None, "--out", help="Also write the JSON results here."),
) -> None:
    """Vehicle IoU the LSS way (logit > 0, summed over the split), by distance band, and
    pictures: the six images beside the predicted and the true BEV."""
    from dogm_pipeline.semantics.camera import EvalConfig, evaluate_on_dataroot
    from predictor.engine.checkpoint import atomic_write_text

    config = EvalConfig(
        batch_size=batch_size,
        device=device,
        max_keyframes=max_keyframes,
        pictures=pictures,
        min_visibility=min_visibility,
    )
    folder = pictures_dir if pictures_dir is not None else run / f"pictures-{split}"
    report = evaluate_on_dataroot(
        run, dataroot, version, config, split=_split(split), pictures_dir=folder
    )
    text = json.dumps(report, indent=2)
    if out is not None:
        atomic_write_text(text + "\n", out)
    if as_json:
        typer.echo(text)
        return
    bands = ", ".join(f"{k} {_fmt(v)}" for k, v in report["bands"].items())
    typer.echo(
        f"{report['preset']} (step {report['steps']}) on {report['version']} {split}, "
        f"{report['keyframes']} keyframes: vehicle IoU {_fmt(report['iou'])} ({bands}); "
        f"{report['visibility']}; two-wheelers as vehicles: "
        f"{'yes' if report['two_wheelers_as_vehicles'] else 'no'}"
    )
    for path in report["pictures"]:
        typer.echo(f"  picture {path}")


@handle_errors
def bench_lss_cmd(
    preset: list[str] | None = typer.Option(
        None, "--preset", help="Preset(s) to time (repeat); default every preset."
    ),
    steps: int = typer.Option(3, "--steps", help="Timed training steps (after one warm-up)."),
    keyframes: int = typer.Option(3, "--keyframes", help="Timed single-keyframe inferences."),
    batch_size: int | None = typer.Option(None, "--batch-size", help="Training batch."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:i]."),
    dataroot: Path | None = typer.Option(
        None, "--dataroot", help="Also time the training data pipeline on this dataroot."
    ),
    version: str = typer.Option("", "--version", help="Table folder of --dataroot."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON list."),
) -> None:
    """Training keyframes/s and inference ms per keyframe (six cameras) of each preset, and
    with --dataroot the data pipeline's keyframes/s per process (the workers it takes)."""
    from dogm_pipeline.semantics.camera import PRESETS, camera_preset
    from dogm_pipeline.semantics.camera.bench import BenchLssConfig, bench_lss

    config = BenchLssConfig(
        train_steps=steps,
        inference_keyframes=keyframes,
        batch_size=batch_size,
        device=device,
        dataroot=dataroot,
        version=version,
    )
    reports = [bench_lss(camera_preset(name), config) for name in (preset or list(PRESETS))]
    if as_json:
        typer.echo(json.dumps(reports, indent=2))
        return
    for r in reports:
        s = r["splat"]
        console.print(
            f"bench lss {r['preset']} on {r['device']} ({r['torch_threads']} threads): "
            f"{r['parameters'] / 1e6:.2f} M parameters; training batch {r['batch_size']}: "
            f"{r['train_keyframes_per_s']:.2f} keyframes/s ({r['train_s_per_step']:.2f} s/step); "
            f"inference {r['inference_ms_per_keyframe']:.0f} ms per keyframe (6 cameras); "
            f"splat of {s['points']:.0f} points fwd+bwd: cumsum {s['cumsum_ms']:.1f} ms, "
            f"index_add {s['index_add_ms']:.1f} ms (default {r['splat_default']}); "
            f"peak RSS {r['peak_rss_mb']:.0f} MB",
            highlight=False,
        )
        if r["data"] is not None:
            d = r["data"]
            console.print(
                f"  data pipeline ({d['keyframes']} keyframes of {dataroot}, augmented, one "
                f"process): {d['keyframes_per_s']:.1f} keyframes/s; --workers "
                f"{d['workers_to_feed']} keep the training step fed",
                highlight=False,
            )


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    lss_app.command("train")(train_cmd)
    lss_app.command("evaluate")(evaluate_cmd)
    app.add_typer(lss_app, name="lss")
    bench_app.command("lss")(bench_lss_cmd)
