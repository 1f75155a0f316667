"""``dogm filter``, ``dogm bench filter`` and ``dogm eval-filter``: the particle DOGM filter."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.table import Table

from cli.common import console, handle_errors
from dogm_pipeline.errors import ConfigError

if TYPE_CHECKING:
    from dogm_pipeline.filter import FilterConfig


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    app.command(name="filter")(filter_scene)
    app.command(name="eval-filter")(eval_filter)
    app.command(name="lidar-stats")(lidar_stats)
    bench_app.command(name="filter")(bench_filter)


def _load_config(config: Path | None, small: bool) -> FilterConfig:
    from dogm_pipeline.filter import FilterConfig

    return FilterConfig.load(config, small=small)


CONFIG_OPT = typer.Option(
    None, "--config", help="JSON file of FilterConfig fields (others default)."
)
SMALL_OPT = typer.Option(
    False, "--small", help="Start from FilterConfig.small() (0.2 m, 400 cells, 2e5 particles)."
)
LIDAR_RATE_OPT = typer.Option(
    "auto",
    "--lidar-rate",
    help="LiDAR records to filter: auto (20 Hz sweeps where every file is present, else "
    "keyframes), sweeps (20 Hz, all files required) or keyframes (2 Hz).",
)


@handle_errors
def filter_scene(
    dataroot: Path = typer.Argument(..., help="nuScenes-format dataroot."),
    version: str = typer.Option(..., "--version", help="Table version, e.g. v1.0-mini."),
    scene: str = typer.Option(..., "--scene", help="Scene name, e.g. scene-0061."),
    out: Path = typer.Option(..., "--out", help="Output folder for the npz grids and PNGs."),
    config: Path | None = CONFIG_OPT,
    small: bool = SMALL_OPT,
    lidar_rate: str = LIDAR_RATE_OPT,
) -> None:
    """Filter one scene; write its keyframe grids (npz) and pictures (states, velocity)."""
    from rich.progress import Progress

    from dogm_pipeline.evaluation.dataset import check_lidar_rate
    from dogm_pipeline.filter import run_scene
    from dogm_pipeline.filter.export import write_frames
    from dogm_pipeline.sensors.nuscenes_reader import NuScenesReader

    cfg = _load_config(config, small)
    record = NuScenesReader(dataroot, version).scene(scene, lidar_rate=check_lidar_rate(lidar_rate))
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(
            f"filtering {scene} ({record.lidar_rate})", total=len(record.lidar)
        )
        frames = run_scene(
            record, cfg, on_sweep=lambda i, n: progress.update(task, completed=i + 1)
        )
    paths = write_frames(frames, out, config_json=json.dumps(cfg.to_dict()))
    console.print(
        f"{scene}: {len(record.lidar)} LiDAR records ({record.lidar_rate}), {len(paths)} keyframe grids -> {out}"
    )


@handle_errors
def bench_filter(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    seconds: float = typer.Option(
        4.0, "--seconds", help="Length of the synthetic scene (20 Hz sweeps)."
    ),
    warmup: int = typer.Option(10, "--warmup", help="Cycles left out of the statistics."),
    config: Path | None = CONFIG_OPT,
    small: bool = SMALL_OPT,
) -> None:
    """Cycle time of the filter (default config) on a synthetic scene made on the fly."""
    from dogm_pipeline.benchmarks.filter import bench_filter as run_bench

    cfg = _load_config(config, small)
    if as_json:
        res = run_bench(cfg, duration_s=seconds, warmup_cycles=warmup)
        print(json.dumps(res))
        return
    with console.status("writing a synthetic scene and running the filter"):
        res = run_bench(cfg, duration_s=seconds, warmup_cycles=warmup)
    table = Table(
        title=f"filter cycle, {res['particles']:,} particles, {res['cells']:,} cells, {res['cycles']} cycles"
    )
    table.add_column("stage")
    table.add_column("median ms", justify="right")
    table.add_column("p90 ms", justify="right")
    for name, st in res["stages"].items():
        table.add_row(name, f"{st['median_ms']:.2f}", f"{st['p90_ms']:.2f}")
    table.add_row("[bold]total[/]", f"[bold]{res['median_ms']:.2f}[/]", f"{res['p90_ms']:.2f}")
    out = res["keyframe_output"]
    if out["keyframes"]:
        table.add_row(
            f"keyframe output ({out['velocity_fusion']} fusion; per keyframe, not in the total)",
            f"{out['median_ms']:.2f}",
            f"{out['p90_ms']:.2f}",
        )
    console.print(table)
    console.print(
        f"real time ({res['realtime_ms']:.0f} ms): x{res['ratio_to_realtime']:.2f}; memory-traffic floor "
        f"{res['floor_ms']:.1f} ms ({res['floor_model']}, copy bandwidth {res['copy_bandwidth_gbps']:.1f} GB/s): "
        f"x{res['ratio_to_floor']:.2f}"
    )


def _strict_json(value: Any) -> Any:
    """``value`` with every NaN float (a metric that does not apply) as None, recursively."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _strict_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_strict_json(v) for v in value]
    return value


def _cell(val: Any) -> str:
    if isinstance(val, float):
        return "n/a" if math.isnan(val) else f"{val:.4f}"
    return str(val)


@handle_errors
def eval_filter(
    dataroot: Path = typer.Argument(..., help="nuScenes-format dataroot (synthetic or real)."),
    version: str = typer.Option(..., "--version", help="Table version."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    scenes: str = typer.Option("", "--scenes", help="Comma-separated scene names (default: all)."),
    config: Path | None = CONFIG_OPT,
    small: bool = SMALL_OPT,
    lidar_rate: str = LIDAR_RATE_OPT,
    pictures: Path | None = typer.Option(
        None,
        "--pictures",
        help="Folder for PNGs of the worst keyframes (false-dynamic static cells, missed movers).",
    ),
    pictures_count: int = typer.Option(6, "--pictures-count", help="How many worst keyframes."),
) -> None:
    """Accuracy of the filter against the synthetic truth file or the annotations."""
    from dogm_pipeline.evaluation.dataset import check_lidar_rate, evaluate_dataset
    from dogm_pipeline.evaluation.pictures import KeyframePictures

    cfg = _load_config(config, small)
    names = [s.strip() for s in scenes.split(",") if s.strip()] or None
    rate = check_lidar_rate(lidar_rate)
    if pictures_count < 1:
        raise ConfigError(f"--pictures-count must be >= 1, got {pictures_count}")
    worst = KeyframePictures(pictures_count) if pictures is not None else None
    if as_json:
        report = evaluate_dataset(
            dataroot, version, cfg, scenes=names, lidar_rate=rate, pictures=worst
        )
        if worst is not None and pictures is not None:
            worst.write(pictures)
        # strict JSON: metrics that do not apply (e.g. free/occupied agreement on real data) are null
        print(json.dumps(_strict_json(report)))
        return
    with console.status("filtering and scoring"):
        report = evaluate_dataset(
            dataroot,
            version,
            cfg,
            scenes=names,
            lidar_rate=rate,
            on_scene=lambda n, i, k: console.print(f"scored {n} ({i + 1}/{k})"),
            pictures=worst,
        )
    table = Table(title=f"filter accuracy ({report['truth']}, {report['lidar_rate']})")
    table.add_column("metric")
    table.add_column("value", justify="right")
    breakdowns = {}
    for key, val in report.items():
        if key in ("scenes", "truth", "lidar_rate", "environment"):
            continue
        if isinstance(val, dict):
            breakdowns[key] = val
            continue
        table.add_row(key, _cell(val))
    console.print(table)
    env = report["environment"]
    console.print(
        f"made by {env['code']} on {env['cpu']} ({env['simd']}), "
        + ", ".join(f"{k} {v}" for k, v in env["packages"].items() if v is not None)
    )
    for key, rows in breakdowns.items():  # one table per breakdown, one row per label
        sub = Table(title=key)
        sub.add_column("label")
        columns = next((list(r) for r in rows.values() if isinstance(r, dict)), ["count"])
        for col in columns:
            sub.add_column(col, justify="right")
        for label, row in rows.items():
            cells = [row[c] for c in columns] if isinstance(row, dict) else [row]
            sub.add_row(label, *(_cell(c) for c in cells))
        console.print(sub)
    if worst is not None and pictures is not None:
        paths = worst.write(pictures)
        console.print(f"{len(paths)} pictures of the worst keyframes -> {pictures}")


@handle_errors
def lidar_stats(
    dataroot: Path = typer.Argument(..., help="nuScenes-format dataroot (synthetic or real)."),
    version: str = typer.Option(..., "--version", help="Table version."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    scenes: str = typer.Option("", "--scenes", help="Comma-separated scene names (default: all)."),
    config: Path | None = CONFIG_OPT,
) -> None:
    """What the keyframe sweeps look like to the filter's sensor model (missing beams,
    below-ground returns, ground spread, depth jumps, scan-to-scan consistency)."""
    from dogm_pipeline.evaluation.lidar_stats import dataset_lidar_stats

    names = [s.strip() for s in scenes.split(",") if s.strip()] or None
    stats = dataset_lidar_stats(dataroot, version, _load_config(config, False), names)
    if as_json:
        print(json.dumps(_strict_json(stats)))
        return
    for name, row in stats.items():
        table = Table(title=f"LiDAR of {name}")
        table.add_column("figure")
        table.add_column("value", justify="right")
        for key, val in row.items():
            table.add_row(key, _cell(val))
        console.print(table)
