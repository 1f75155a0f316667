"""``dogm benchmark``: the forecasting benchmark end to end (predictor/benchmark/)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import typer

from cli.cluster_options import cluster_options
from cli.common import console, err_console, handle_errors


def _csv(value: str, name: str) -> tuple[str, ...]:
    items = tuple(v.strip() for v in value.split(",") if v.strip())
    if not items:
        from predictor.errors import ConfigError

        raise ConfigError(f"{name} must name at least one value, got {value!r}")
    return items


def _steps(value: str) -> tuple[int, ...]:
    from predictor.errors import ConfigError

    try:
        return tuple(int(v) for v in _csv(value, "--steps"))
    except ValueError:
        raise ConfigError(
            f"--steps must be step counts separated by commas, got {value!r}"
        ) from None


@handle_errors
@cluster_options
def benchmark_cmd(
    out: Path = typer.Argument(..., help="Folder of the benchmark (resumed when it exists)."),
    scenes: int = typer.Option(40, "--scenes", help="Synthetic scenes in all (train + val)."),
    val_scenes: int = typer.Option(10, "--val-scenes", help="Held-out validation scenes."),
    seconds: float = typer.Option(20.0, "--seconds", help="Length of each scene, seconds."),
    world_seed: int = typer.Option(0, "--world-seed", help="Seed of the world and camera model."),
    preset: str = typer.Option("tiny", "--preset", help="tiny (CPU) or paper presets."),
    rows: str | None = typer.Option(
        None, "--rows", help="Presets to train, comma-separated (default: Table I and PredRNN)."
    ),
    semantics: str = typer.Option(
        "none,lss,gt", "--semantics", help="Stores by semantics source, comma-separated."
    ),
    seeds: int = typer.Option(2, "--seeds", help="Training seeds per row and store."),
    first_seed: int = typer.Option(
        0, "--first-seed", help="First training seed (seeds first..first+seeds-1)."
    ),
    steps: str = typer.Option(
        "250,500,1000", "--steps", help="Learning-curve points (steps); the last is the budget."
    ),
    camera_steps: int = typer.Option(3000, "--camera-steps", help="Camera model training steps."),
    batch_size: int | None = typer.Option(None, "--batch-size", help="Overrides the presets'."),
    max_windows: int | None = typer.Option(
        None, "--max-windows", help="Evaluate the first N val windows only."
    ),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:i]."),
    config_file: Path | None = typer.Option(
        None, "--config", help="Preprocess config JSON of the stores (semantics set per store)."
    ),
    stop_after: str | None = typer.Option(
        None, "--stop-after", help="world, camera, stores or runs: stop after that stage."
    ),
    report_only: bool = typer.Option(
        False, "--report-only", help="Run nothing: write the tables of the points done so far."
    ),
    cluster: Any = None,
) -> None:
    """Synthetic world -> camera model -> stores (semantics none / lss / gt) -> every row
    trained with several seeds and evaluated on held-out scenes -> tables (benchmark.md).
    Rerun the same command to resume; preprocessing takes the cluster options."""
    from predictor.benchmark import BenchmarkConfig, run_benchmark, write_report
    from predictor.benchmark.config import CAMERA_PRESETS

    if preset not in CAMERA_PRESETS:
        from predictor.errors import ConfigError

        raise ConfigError(f"--preset must be 'tiny' or 'paper', got {preset!r}")
    preprocess = None
    if config_file is not None:
        from dogm_pipeline.preprocess import PreprocessConfig

        preprocess = PreprocessConfig.from_file(config_file).to_dict()
    config = BenchmarkConfig(
        scenes=scenes,
        val_scenes=val_scenes,
        seconds=seconds,
        world_seed=world_seed,
        size=preset,  # type: ignore[arg-type]
        rows=None if rows is None else _csv(rows, "--rows"),
        semantics=_csv(semantics, "--semantics"),
        seeds=seeds,
        first_seed=first_seed,
        steps=_steps(steps),
        camera_preset=CAMERA_PRESETS[preset],
        camera_steps=camera_steps,
        batch_size=batch_size,
        max_windows=max_windows,
        device=device,
        preprocess=preprocess,
    )
    t0 = time.perf_counter()

    def on_event(stage: str, message: str) -> None:
        err_console.print(f"[{stage}] {message}", highlight=False, markup=False)

    if report_only:
        from predictor.benchmark.stages import open_benchmark

        if not (out / "benchmark.json").is_file():
            from predictor.errors import ConfigError

            raise ConfigError(f"{out} holds no benchmark (no benchmark.json): run it first")
        layout = open_benchmark(out, config)
    else:
        layout = run_benchmark(
            out, config, cluster=cluster, stop_after=stop_after, on_event=on_event
        )
    if stop_after not in (None, "runs"):
        console.print(f"stopped after {stop_after}; rerun without --stop-after to go on")
        return
    summary = write_report(layout, config)
    typer.echo(summary["markdown"])
    console.print(
        f"benchmark in {time.perf_counter() - t0:.0f} s (this call); tables: {layout.markdown}, "
        f"{layout.results}; HTML reports: {layout.root / 'runs'}/<semantics>/seed-<k>/report/",
        highlight=False,
    )


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    del bench_app
    app.command("benchmark")(benchmark_cmd)
