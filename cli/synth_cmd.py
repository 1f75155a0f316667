"""``dogm synth``: write a synthetic nuScenes-format world."""

from __future__ import annotations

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
    camera_scale: float,
    cameras: bool,
    instance_masks: bool = False,
) -> SynthConfig:
    from dogm_pipeline.errors import ConfigError
    from dogm_pipeline.synthetic import SynthConfig

    try:
        return SynthConfig(
            num_scenes=scenes,
            duration_s=seconds,
            seed=seed,
            camera_scale=camera_scale,
            cameras=cameras,
            instance_masks=instance_masks,
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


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
    instance_masks: bool = typer.Option(
        False, "--instance-masks", help="Also write a uint16 PNG instance mask per keyframe image."
    ),
) -> None:
    """Write a synthetic world that NuScenes(version="v1.0-synthetic", dataroot=OUT) loads."""
    from dogm_pipeline.synthetic import TRUTH_DIR, VERSION, write_world

    cfg = _config(scenes, seconds, seed, camera_scale, cameras, instance_masks)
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
    camera_scale: float = typer.Option(0.25, "--camera-scale", help="Image size factor."),
    seed: int = typer.Option(0, "--seed", help="Seed of the world."),
    cameras: bool = typer.Option(True, "--cameras/--no-cameras", help="Render the cameras."),
) -> None:
    """Time the generation of one scene (in a temporary folder) and print its statistics."""
    import json
    import tempfile

    import numpy as np

    from dogm_pipeline.synthetic import TRUTH_DIR, VERSION, write_world

    cfg = _config(1, seconds, seed, camera_scale, cameras)
    with tempfile.TemporaryDirectory(prefix="dogm-bench-synth-") as tmp:
        out = Path(tmp)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        names = write_world(out, cfg)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        with np.load(out / TRUTH_DIR / f"{names[0]}.npz") as truth:
            points = truth["lidar_points_per_sweep"]
            num_objects = len(truth["object_category"])
        records = json.loads((out / VERSION / "sample_data.json").read_text())
        num_images = sum(1 for r in records if r["fileformat"] == "jpg")
        num_anns = len(json.loads((out / VERSION / "sample_annotation.json").read_text()))
        size_mb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6
    cams = f"camera scale {camera_scale:g}" if cameras else "no cameras"
    table = Table(title=f"dogm bench synth: one {seconds:g} s scene, {cams}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for key, value in (
        ("wall time (s)", f"{wall:.1f}"),
        ("CPU time of this process (s)", f"{cpu:.1f}"),
        ("LiDAR sweeps", str(len(points))),
        (
            "points per sweep min / mean / max",
            f"{points.min()} / {points.mean():.0f} / {points.max()}",
        ),
        ("camera images", str(num_images)),
        ("objects / annotations", f"{num_objects} / {num_anns}"),
        ("written (MB)", f"{size_mb:.0f}"),
    ):
        table.add_row(key, value)
    console.print(table)
