"""``dogm synth``: write a synthetic nuScenes-format world."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.table import Table

from cli.common import console, handle_errors


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    app.command(name="synth")(synth)


@handle_errors
def synth(
    out: Path = typer.Argument(..., help="Dataroot to write (created if absent)."),
    scenes: int = typer.Option(1, "--scenes", help="Number of scenes."),
    seconds: float = typer.Option(20.0, "--seconds", help="Length of each scene, seconds."),
    seed: int = typer.Option(0, "--seed", help="Seed of every random choice."),
    camera_scale: float = typer.Option(
        0.25, "--camera-scale", help="Image size factor (1.0 gives 1600 x 900)."
    ),
    cameras: bool = typer.Option(True, "--cameras/--no-cameras", help="Write the 6 cameras."),
) -> None:
    """Write a synthetic world that NuScenes(version="v1.0-synthetic", dataroot=OUT) loads."""
    from dogm_pipeline.errors import ConfigError
    from dogm_pipeline.synthetic import TRUTH_DIR, VERSION, SynthConfig, write_world

    try:
        cfg = SynthConfig(
            num_scenes=scenes,
            duration_s=seconds,
            seed=seed,
            camera_scale=camera_scale,
            cameras=cameras,
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    start = time.perf_counter()
    with console.status(f"writing {scenes} synthetic scene(s) to {out}"):
        names = write_world(out, cfg)
    elapsed = time.perf_counter() - start
    table = Table(title=f"synthetic world (seed {seed}) in {elapsed:.1f} s")
    table.add_column("scene")
    table.add_column("keyframes", justify="right")
    table.add_column("sweeps", justify="right")
    table.add_column("truth")
    for name in names:
        table.add_row(
            name, str(cfg.num_keyframes), str(cfg.num_sweeps), str(out / TRUTH_DIR / f"{name}.npz")
        )
    console.print(table)
    console.print(f"tables: {out / VERSION}")
    console.print(f"dataroot: {out}  (version {VERSION})")
