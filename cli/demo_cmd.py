"""``dogm demo``: every stage on a synthetic world, through the same commands a user runs."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from cli.common import console, handle_errors
from dogm_pipeline.errors import DogmError

SYNTH_VERSION = "v1.0-synthetic"
#: Training steps of the demo's camera model (a few minutes on two CPU cores).
DEMO_CAMERA_STEPS = 150


class DemoStepError(DogmError):
    """A step of the demo failed; its own error was printed above."""


def _run_step(app: typer.Typer, title: str, args: list[str]) -> float:
    """Run one ``dogm`` command in-process; seconds taken. Raises DemoStepError on failure."""
    console.rule(f"[bold]{title}[/]: dogm {' '.join(args)}")
    command = typer.main.get_command(app)
    t0 = time.perf_counter()
    try:
        code = command.main(args, prog_name="dogm", standalone_mode=False)
    except typer.Exit as exc:
        code = exc.exit_code
    except Exception as exc:  # typer's usage errors carry an exit code; anything else is a bug
        if not hasattr(exc, "exit_code"):
            raise
        if hasattr(exc, "show"):
            exc.show()
        code = exc.exit_code
    if code not in (None, 0):
        raise DemoStepError(f"demo step {title!r} (dogm {' '.join(args)}) exited with {code}")
    return time.perf_counter() - t0


def demo(
    out: Path = typer.Option(Path("demo_out"), "--out", help="Folder for everything written."),
    scenes: int = typer.Option(2, "--scenes", help="Synthetic training scenes."),
    val_scenes: int = typer.Option(
        1, "--val-scenes", min=1, help="Held-out validation scenes (evaluated and drawn)."
    ),
    seconds: float = typer.Option(8.0, "--seconds", help="Length of each scene in seconds."),
    steps: int = typer.Option(300, "--steps", help="Training steps of the tiny predictor."),
    camera_steps: int = typer.Option(
        DEMO_CAMERA_STEPS, "--camera-steps", help="Training steps of the tiny camera model."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the world and of training."),
) -> None:
    """Synthetic world -> DOGM pictures -> tiny camera model -> zarr store with its semantics
    -> tiny predictor trained on the train scenes -> evaluation, report and pictures on the
    held-out validation scene."""
    from cli.app import app

    out = out.expanduser().resolve()
    world, dogm_dir, store = out / "world", out / "dogm", out / "store.zarr"
    run_dir, report = out / "run-tiny", out / "evaluation.json"
    report_dir, render_dir = out / "report", out / "render"
    camera_run = out / "run-lss"
    timings: dict[str, float] = {}
    timings["synth"] = _run_step(
        app,
        "synthetic world",
        [
            "synth",
            str(world),
            "--scenes",
            str(scenes + val_scenes),
            "--val-scenes",
            str(val_scenes),
            "--seconds",
            str(seconds),
            "--seed",
            str(seed),
        ],
    )
    from dogm_pipeline.sensors import NuScenesReader

    scene_names = NuScenesReader(world, SYNTH_VERSION).scene_names()
    first_scene, val_scene = scene_names[0], scene_names[-1]
    timings["filter"] = _run_step(
        app,
        "DOGM filter on one scene",
        [
            "filter",
            str(world),
            "--version",
            SYNTH_VERSION,
            "--scene",
            first_scene,
            "--out",
            str(dogm_dir),
        ],
    )
    timings["camera"] = _run_step(
        app,
        "train the tiny camera model on the train scenes",
        [
            "lss",
            "train",
            str(world),
            "--version",
            SYNTH_VERSION,
            "--out",
            str(camera_run),
            "--preset",
            "tiny",
            "--steps",
            str(camera_steps),
            "--split",
            "train",
            "--val-split",
            "val",
            "--seed",
            str(seed),
            "--checkpoint-every",
            str(max(camera_steps // 2, 1)),
            "--device",
            "cpu",
        ],
    )
    timings["preprocess"] = _run_step(
        app,
        "preprocess into a store, semantics from the camera model",
        [
            "preprocess",
            str(world),
            "--version",
            SYNTH_VERSION,
            "--out",
            str(store),
            "--semantics",
            "lss",
            "--semantics-model",
            str(camera_run),
        ],
    )
    timings["validate"] = _run_step(app, "validate the store", ["validate", str(store)])
    from cli.store_cmd import print_store_summary

    print_store_summary(store)
    timings["train"] = _run_step(
        app,
        "train the tiny predictor",
        [
            "train",
            str(store),
            "--preset",
            "tiny",
            "--out",
            str(run_dir),
            "--steps",
            str(steps),
            "--split",
            "train",
            "--seed",
            str(seed),
            "--checkpoint-every",
            str(max(steps // 2, 1)),
        ],
    )
    timings["evaluate"] = _run_step(
        app,
        "evaluate on the held-out val scene",
        [
            "evaluate",
            str(run_dir),
            str(store),
            "--split",
            "val",
            "--out",
            str(report),
            "--report",
            str(report_dir),
        ],
    )
    render = ["render", str(store), "--out", str(render_dir), "--scene", val_scene]
    timings["render"] = _run_step(app, "draw a val window", render)
    timings["render"] += _run_step(
        app, "draw its prediction", [*render, "--run", str(run_dir), "--device", "cpu"]
    )
    console.rule("[bold green]demo done[/]")
    console.print(
        "seconds per stage: " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()),
        highlight=False,
    )
    for label, path in (
        ("synthetic world", world),
        ("DOGM grids and pictures", dogm_dir),
        ("camera model", camera_run),
        ("store", store),
        ("training run", run_dir),
        ("evaluation (JSON)", report),
        ("pictures of a val window", render_dir),
    ):
        console.print(f"  {label:<24} {path}", highlight=False)
    from predictor.report import REPORT_PAGE

    console.print(
        f"open {report_dir / REPORT_PAGE} in a browser (no server needed) for the report, "
        f"and the PNGs in {render_dir} for the window and its prediction",
        highlight=False,
    )


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``dogm demo``."""
    app.command("demo")(handle_errors(demo))
