"""Store commands: ``dogm preprocess``, ``dogm validate``, ``dogm regen-flow``, ``dogm bench
preprocess`` and ``dogm bench loader``.

Exit codes: 0 success; 1 an error (bad input, refused store, a failed scene without
--keep-going); 2 with --keep-going when some scenes failed and were skipped (the others are
written; the summary lists why each one failed).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from cli.cluster_options import cluster_options, print_cluster_info, where
from cli.common import console, err_console, handle_errors
from dogm_pipeline.errors import ConfigError

if TYPE_CHECKING:
    from dogm_pipeline.preprocess.cluster import ClusterConfig

#: exit code of a --keep-going run in which scenes failed
EXIT_SCENES_FAILED = 2


def _model_line(record: dict[str, Any] | None) -> str:
    if not record:
        return "-"
    iou = record.get("val_iou")
    iou_text = (
        f"val IoU {iou:.3f} ({record.get('val_split')})" if iou is not None else "not validated"
    )
    return (
        f"{record['preset']}, {record['steps']} steps, {iou_text}, sha256 "
        f"{record['checkpoint_sha256'][:12]}, {record['run_dir']}"
    )


def print_store_summary(path: Path) -> dict[str, Any]:
    """Print a table of :func:`dogm_pipeline.storage.summarize_store` and return it (for demo)."""
    from dogm_pipeline.storage import summarize_store

    s = summarize_store(path)
    table = Table(title=f"store {s['path']}", show_header=False)
    table.add_column("key")
    table.add_column("value")
    src = s["source"] or {}
    rows = [
        ("schema version", s["schema_version"]),
        ("source", f"{src.get('dataroot')} ({src.get('version')})"),
        ("code version", s["code_version"]),
        ("scenes committed", f"{s['scenes_committed']} / {s['scenes']}"),
        ("windows complete", f"{s['windows_complete']} / {s['windows']}"),
        ("per split", ", ".join(f"{k}: {v}" for k, v in s["windows_complete_per_split"].items())),
        ("semantics", s["semantics_label"]),
        ("semantics model", _model_line(s["semantics_model"])),
        ("flow", s["flow_mode"]),
        ("size on disk", f"{s['bytes_total'] / 1e6:.1f} MB"),
        (
            "bytes per window",
            f"{s['bytes_per_window'] / 1e3:.0f} kB" if s["bytes_per_window"] else "-",
        ),
    ]
    for k, v in rows:
        table.add_row(k, str(v))
    console.print(table)
    return s


def _first_line(text: str) -> str:
    lines = text.strip().splitlines()
    return lines[0] if lines else ""


def _retried(deaths: int) -> str:
    return f", rerun {deaths}x: its worker died" if deaths else ""


@handle_errors
@cluster_options
def preprocess_cmd(
    dataroot: Path = typer.Argument(
        ..., help="nuScenes dataroot (holds <version>/, samples/, sweeps/)."
    ),
    version: str = typer.Option(..., "--version", help="Table folder, e.g. v1.0-trainval."),
    out: Path = typer.Option(
        ..., "--out", help="Store to write (zarr v3 directory); resumed when it exists."
    ),
    scenes: list[str] | None = typer.Option(
        None, "--scenes", help="Scene names (repeat or comma-separate); default all."
    ),
    semantics: str | None = typer.Option(
        None,
        "--semantics",
        help="Semantics source: lss (the cameras, the default; needs --semantics-model), "
        "gt (the oracle upper bound: annotations) or none.",
    ),
    semantics_model: Path | None = typer.Option(
        None, "--semantics-model", help="Camera run directory of dogm lss train (for lss)."
    ),
    device: str = typer.Option(
        "cpu", "--device", help="Where the camera model runs: cpu or cuda[:i]."
    ),
    semantics_batch_size: int = typer.Option(
        4, "--semantics-batch-size", help="Keyframes per camera-model inference batch."
    ),
    config_file: Path | None = typer.Option(
        None, "--config", help="JSON preprocess config (see PreprocessConfig)."
    ),
    keep_going: bool = typer.Option(
        False, "--keep-going", help="Skip and report failing scenes (exit code 2)."
    ),
    overwrite: bool = typer.Option(
        False, "--overwrite", help="Replace a store made with another config."
    ),
    flow: str | None = typer.Option(
        None, "--flow", help="Ground-truth flow: centroid (paper) or rigid."
    ),
    lidar_rate: str | None = typer.Option(None, "--lidar-rate", help="auto, sweeps or keyframes."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    cluster: ClusterConfig | None = None,
) -> None:
    """Filter every scene, make ground truth and windows, write a resumable store.

    Scenes run in this process, on local worker processes (--workers), on a running Dask
    cluster (--scheduler) or on SLURM / OAR jobs (--cluster); see the README."""
    from dogm_pipeline.preprocess import PreprocessConfig, ProgressHooks, preprocess
    from dogm_pipeline.preprocess.execution import IN_PROCESS

    record = None
    if semantics_model is not None:
        from dogm_pipeline.semantics.camera import model_record

        record = model_record(semantics_model)
    config = PreprocessConfig.load(
        config_file,
        semantics=semantics,
        semantics_model=record,
        flow_mode=flow,
        lidar_rate=lidar_rate,
    )
    names = [n for s in scenes or [] for n in s.split(",") if n] or None
    progress = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        disable=as_json,
    )
    tasks: dict[str, Any] = {}

    def on_plan(plans: list[Any], todo: list[str]) -> None:
        tasks["scenes"] = progress.add_task(
            "scenes", total=len(plans), completed=len(plans) - len(todo)
        )

    def on_start(name: str, sweeps: int, worker: str) -> None:
        tasks[name] = progress.add_task(f"  {name} sweeps", total=sweeps)
        progress.console.print(f"{name} started {where(worker)}", highlight=False)

    def on_sweep(name: str, i: int, n: int) -> None:
        if name in tasks:
            progress.update(tasks[name], completed=i)

    def on_done(result: Any) -> None:
        progress.advance(tasks["scenes"])
        if result.name in tasks:
            progress.remove_task(tasks.pop(result.name))
        at = f" {where(result.worker)}" if result.worker else ""
        if result.status == "failed":
            line = f"[red]{result.name} failed{at}: {_first_line(result.reason)}[/]"
        else:
            line = f"{result.name} {result.status}{at} ({result.seconds:.1f} s)"
        progress.console.print(line + _retried(result.worker_deaths), highlight=False)

    hooks = ProgressHooks(
        on_cluster=print_cluster_info,
        on_plan=on_plan,
        on_scene_start=on_start,
        on_sweep=on_sweep,
        on_scene_done=on_done,
    )
    with progress:
        summary = preprocess(
            dataroot,
            version,
            out,
            config,
            scenes=names,
            keep_going=keep_going,
            overwrite=overwrite,
            cluster=cluster,
            hooks=hooks,
            semantics_device=device,
            semantics_batch_size=semantics_batch_size,
        )
    report = summary.to_dict()
    if as_json:
        typer.echo(json.dumps(report, indent=2))
    else:
        table = Table(title=f"preprocess -> {summary.store} ({summary.seconds:.1f} s)")
        # the worker column only where scenes ran on workers (not all in this process)
        remote = any(r.worker not in ("", IN_PROCESS) for r in summary.results)
        columns = ("scene", "status", "windows", "sweeps", "seconds", "worker", "reason")
        for col in columns if remote else tuple(c for c in columns if c != "worker"):
            table.add_column(col)
        for r in summary.results:
            style = {"written": "green", "skipped": "yellow", "failed": "red"}[r.status]
            cells = [r.name, f"[{style}]{r.status}[/]", str(r.windows), str(r.sweeps)]
            cells += [f"{r.seconds:.1f}"] + ([r.worker] if remote else [])
            table.add_row(*cells, r.reason + _retried(r.worker_deaths))
        console.print(table)
        for r in summary.results:
            if r.status == "written" and not r.windows:
                err_console.print(
                    f"[yellow]warning:[/] scene {r.name}: {r.reason}",
                    highlight=False,
                    soft_wrap=True,
                )
        if report["seconds_per_scene_second"] is not None:
            console.print(
                f"{report['seconds_per_scene_second']:.2f} s of processing per second of scene"
            )
    if summary.failed:
        err_console.print(f"[bold red]{len(summary.failed)} scene(s) failed and were skipped[/]")
        raise typer.Exit(code=EXIT_SCENES_FAILED)


@handle_errors
def validate_cmd(
    store: Path = typer.Argument(..., help="Store to check against its schema."),
    max_windows: int | None = typer.Option(
        None, "--max-windows", help="Check values of at most N windows."
    ),
    deep: bool = typer.Option(
        False,
        "--deep",
        help="Read every chunk of every committed scene and compare its CRC32 with the one "
        "recorded when the scene committed (run it after a crash or a copy).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the problems as JSON."),
) -> None:
    """List every problem of a store (schema v1); exit code 1 when there is one."""
    from data_schemas import v1
    from dogm_pipeline.storage import validate_store

    problems = validate_store(store, max_windows=max_windows, deep=deep)
    errors = [p for p in problems if p.is_error]
    if as_json:
        typer.echo(
            json.dumps(
                [
                    {"location": p.location, "message": p.message, "severity": p.severity}
                    for p in problems
                ],
                indent=2,
            )
        )
    else:
        for p in problems:
            style = "red" if p.is_error else "yellow"
            console.print(f"[{style}]{p.location}[/]: {p.message}", highlight=False)
        notes = f" ({len(problems) - len(errors)} note(s))" if len(errors) < len(problems) else ""
        if not errors:
            checked = "every chunk read" if deep else "chunks present"
            label = v1.semantics_label(v1.open_store(store).attributes.semantics)
            console.print(
                f"[green]{store}: valid (schema v1, {checked}){notes}[/]; semantics: {label}"
            )
        else:
            err_console.print(f"[bold red]{len(errors)} problem(s)[/] in {store}{notes}")
    if errors:
        raise typer.Exit(code=1)


@handle_errors
@cluster_options
def regen_flow_cmd(
    store: Path = typer.Argument(..., help="Store whose ground truth to recompute."),
    dataroot: Path = typer.Option(
        ..., "--dataroot", help="nuScenes dataroot the store was made from."
    ),
    version: str = typer.Option(..., "--version", help="Table folder."),
    flow: str | None = typer.Option(
        None, "--flow", help="centroid or rigid (default: the store's)."
    ),
    cluster: ClusterConfig | None = None,
) -> None:
    """Recompute vehicle grids, instances, flows, validity and dynamic flags (no filter).

    Scene by scene, where the cluster options say; the new arrays replace the old ones at
    once when every scene is done."""
    from dogm_pipeline.preprocess import regen_flow

    if flow is not None and flow not in ("centroid", "rigid"):
        raise ConfigError(f"--flow must be centroid or rigid, got {flow!r}")
    with Progress(
        TextColumn("scenes"), BarColumn(), MofNCompleteColumn(), console=err_console
    ) as progress:
        task = progress.add_task("scenes", total=None)

        def on_scene(outcome: Any, done: int, total: int) -> None:
            progress.update(task, completed=done, total=total)
            if outcome.worker_deaths:
                progress.console.print(
                    f"{outcome.name} staged {where(outcome.worker)}"
                    + _retried(outcome.worker_deaths),
                    highlight=False,
                )

        s = regen_flow(
            store,
            dataroot,
            version,
            flow_mode=flow,
            cluster=cluster,
            on_cluster=print_cluster_info,
            on_scene=on_scene,
        )
    console.print(
        f"regenerated {s.windows} windows of {s.scenes} scenes ({s.flow_mode} flow) in {s.seconds:.1f} s"
    )


@handle_errors
def bench_loader_cmd(
    store: Path | None = typer.Option(
        None, "--store", help="Store to read (default: make one in a temp dir)."
    ),
    batch_size: int = typer.Option(4, "--batch-size"),
    workers: list[int] = typer.Option(
        [0, 1, 2], "--workers", help="DataLoader worker processes; repeat for several runs."
    ),
    epochs: int = typer.Option(2, "--epochs"),
    train_preset: str = typer.Option(
        "tiny",
        "--train-preset",
        help="Preset whose CPU training step the loader feeds ('none': no step).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Windows per second read from a store through a DataLoader: float32 and compact batches
    with 0, 1, 2 workers, then the compact loader feeding a training step."""
    from dogm_pipeline.benchmarks.stores import benchmark_store
    from predictor.data.bench import bench_loader

    step = None if train_preset == "none" else train_preset
    with tempfile.TemporaryDirectory() as tmp:
        path = store if store is not None else benchmark_store(Path(tmp))
        report = bench_loader(
            path, batch_size=batch_size, workers=workers, epochs=epochs, train_preset=step
        )
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    table = Table(
        title=f"loader: {report['windows_in_store']} windows of {report['store']}, "
        f"batch {batch_size}, {epochs} epochs (first batch untimed)"
    )
    for col in ("workers", "batch", "step", "windows/s", "MB / window", "waiting s"):
        table.add_column(col, justify="right")
    for r in report["runs"]:
        table.add_row(
            str(r["workers"]),
            "compact" if r["compact"] else "float32",
            train_preset if r["train_step"] else "-",
            f"{r['windows_per_s']:.1f}",
            f"{r['bytes_per_window'] / 1e6:.2f}",
            "-" if r["waiting_s"] is None else f"{r['waiting_s']:.2f}",
        )
    console.print(table)
    if report["step_only_windows_per_s"] is not None:
        console.print(
            f"the {train_preset} step alone: {report['step_only_windows_per_s']:.1f} windows/s "
            "(a loader feeding it slower starves it)"
        )


@handle_errors
def bench_preprocess_cmd(
    dataroot: Path | None = typer.Option(
        None, "--dataroot", help="nuScenes dataroot (default: a synthetic 8 s scene)."
    ),
    version: str | None = typer.Option(None, "--version", help="Table folder of --dataroot."),
    scene: str | None = typer.Option(None, "--scene", help="Scene name (default: the first)."),
    config_file: Path | None = typer.Option(
        None, "--config", help="JSON preprocess config (default: PreprocessConfig())."
    ),
    lidar_rate: str | None = typer.Option(None, "--lidar-rate", help="auto, sweeps or keyframes."),
    semantics: str | None = typer.Option(None, "--semantics", help="Semantics source."),
    repeats: int = typer.Option(
        2, "--repeats", help="Runs of the scene in this process; the last one is reported."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Seconds of processing per second of scene, stage by stage, for one scene."""
    from dogm_pipeline.benchmarks.preprocess import bench_preprocess
    from dogm_pipeline.preprocess import PreprocessConfig

    config = PreprocessConfig.load(config_file, semantics=semantics, lidar_rate=lidar_rate)
    if as_json:
        report = bench_preprocess(dataroot, version, scene, config, repeats=repeats)
        typer.echo(json.dumps(report, indent=2))
        return
    with err_console.status(f"preprocessing one scene {repeats} time(s)"):
        report = bench_preprocess(dataroot, version, scene, config, repeats=repeats)
    table = Table(
        title=f"preprocess {report['scene']}: {report['scene_seconds']:.1f} s of scene, "
        f"{report['sweeps']} LiDAR records ({report['lidar_rate']}), {report['windows']} windows, "
        f"{report['particles']:,} particles"
    )
    for col in ("stage", "wall s", "wall s / scene s", "CPU s / scene s", "share"):
        table.add_column(col, justify="left" if col == "stage" else "right")
    for name, st in report["stages"].items():
        table.add_row(
            name,
            f"{st['wall_s']:.2f}",
            f"{st['wall_s_per_scene_s']:.3f}",
            f"{st['cpu_s_per_scene_s']:.3f}",
            f"{100 * st['wall_share']:.1f} %",
        )
    tot = report["total"]
    table.add_row(
        "[bold]total[/]",
        f"[bold]{tot['wall_s']:.2f}[/]",
        f"[bold]{tot['wall_s_per_scene_s']:.3f}[/]",
        f"{tot['cpu_s_per_scene_s']:.3f}",
        "100 %",
    )
    console.print(table)
    first = report["first_run"]
    load = report["load_average"]["before"]
    if report["peak_rss_mb"] is not None:
        console.print(f"peak resident memory of the last run: {report['peak_rss_mb']:.0f} MB")
    console.print(
        f"first run in this process: {first['wall_s_per_scene_s']:.3f} s / scene s "
        f"({first['wall_s'] - tot['wall_s']:+.2f} s against the last); load average before "
        f"{load[0]:.1f} on {report['cpu_count']} CPUs"
    )
    nb = first["numba"]
    console.print(
        f"numba in the first run: {nb['kernels']} kernels, {nb['loaded_from_cache']} loaded from "
        f"the cache, {nb['compiled']} compiled"
        + (f" ({', '.join(nb['compiled_kernels'])})" if nb["compiled"] else "")
        + f"; cache in {', '.join(nb['cache_dirs']) or '-'}",
        highlight=False,
    )


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    app.command("preprocess")(preprocess_cmd)
    app.command("validate")(validate_cmd)
    app.command("regen-flow")(regen_flow_cmd)
    bench_app.command("preprocess")(bench_preprocess_cmd)
    bench_app.command("loader")(bench_loader_cmd)
