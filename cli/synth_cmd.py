"""``dogm synth``: write a synthetic nuScenes-format world."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.table import Table

from cli.common import console, handle_errors

if TYPE_CHECKING:
    from dogm_pipeline.synthetic import SynthConfig


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    app.command(name="synth")(synth)
    bench_app.command(name="synth")(bench_synth)


def _config(
    scenes: int,
    seconds: float,
    seed: int,
    camera_scale: float | None,
    cameras: bool,
    instance_masks: bool = False,
    realistic_lidar: bool = False,
    val_scenes: int = 0,
) -> SynthConfig:
    from dogm_pipeline.synthetic import SynthConfig

    make = SynthConfig.realistic if realistic_lidar else SynthConfig
    config = make(
        num_scenes=scenes,
        val_scenes=val_scenes,
        duration_s=seconds,
        seed=seed,
        cameras=cameras,
        instance_masks=instance_masks,
    )
    return (
        config if camera_scale is None else dataclasses.replace(config, camera_scale=camera_scale)
    )


@handle_errors
def synth(
    out: Path = typer.Argument(..., help="Dataroot to write (created if absent)."),
    scenes: int = typer.Option(1, "--scenes", help="Number of scenes."),
    val_scenes: int = typer.Option(
        0, "--val-scenes", help="How many of them (the last) are validation scenes (synth-val-*)."
    ),
    seconds: float = typer.Option(20.0, "--seconds", help="Length of each scene, seconds."),
    seed: int = typer.Option(0, "--seed", help="Seed of every random choice."),
    camera_scale: float | None = typer.Option(
        None,
        "--camera-scale",
        help="Image size factor (1.0 gives 1600 x 900; default: SynthConfig's).",
    ),
    cameras: bool = typer.Option(True, "--cameras/--no-cameras", help="Write the 6 cameras."),
    instance_masks: bool = typer.Option(
        False, "--instance-masks", help="Also write a uint16 PNG instance mask per keyframe image."
    ),
    realistic_lidar: bool = typer.Option(
        False,
        "--realistic-lidar",
        help="The real-LiDAR effects at their measured values (SynthConfig.realistic: runs of "
        "missing beams, below-ground reflections, porous vegetation, street clutter).",
    ),
) -> None:
    """Write a synthetic world that NuScenes(version="v1.0-synthetic", dataroot=OUT) loads."""
    from dogm_pipeline.synthetic import TRUTH_DIR, VERSION, write_world

    cfg = _config(
        scenes, seconds, seed, camera_scale, cameras, instance_masks, realistic_lidar, val_scenes
    )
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


@handle_errors
def bench_synth(
    seconds: float = typer.Option(20.0, "--seconds", help="Length of the scene, seconds."),
    camera_scale: float | None = typer.Option(
        None, "--camera-scale", help="Image size factor (default: SynthConfig's)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the world."),
    cameras: bool = typer.Option(True, "--cameras/--no-cameras", help="Render the cameras."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Time the generation of one scene (in a temporary folder) and print its statistics."""
    from dogm_pipeline.benchmarks.synth import bench_synth as run_bench

    cfg = _config(1, seconds, seed, camera_scale, cameras)
    r = run_bench(cfg)
    if as_json:
        typer.echo(json.dumps(r))
        return
    cams = f"camera scale {cfg.camera_scale:g}" if cameras else "no cameras"
    table = Table(title=f"dogm bench synth: one {seconds:g} s scene, {cams}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for key, value in (
        ("wall time (s)", f"{r['wall_s']:.1f}"),
        ("CPU time of this process (s)", f"{r['cpu_s']:.1f}"),
        ("LiDAR sweeps", str(r["sweeps"])),
        (
            "points per sweep min / mean / max",
            f"{r['points_min']} / {r['points_mean']:.0f} / {r['points_max']}",
        ),
        ("camera images", str(r["images"])),
        ("objects / annotations", f"{r['objects']} / {r['annotations']}"),
        ("written (MB)", f"{r['written_mb']:.0f}"),
    ):
        table.add_row(key, value)
    console.print(table)
