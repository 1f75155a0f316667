"""``dogm info``: what a dataroot holds."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.table import Table

from cli.common import console, handle_errors
from dogm_pipeline.sensors.inventory import dataroot_inventory


def info(
    dataroot: Path = typer.Argument(..., help="nuScenes dataroot (holds <version>/, samples/)."),
    version: str = typer.Option("v1.0-mini", "--version", help="Table folder, e.g. v1.0-trainval."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Scenes, keyframes, LiDAR sweeps present and missing, annotations per class."""
    report = dataroot_inventory(dataroot, version)
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    table = Table(title=f"{report['version']} at {report['dataroot']}")
    for col in ("scene", "split", "keyframes", "LiDAR records", "files present", "missing"):
        table.add_column(col, justify="right" if col != "scene" else "left")
    for s in report["scenes"]:  # type: ignore[attr-defined]
        table.add_row(
            s["name"],
            s["split"],
            str(s["keyframes"]),
            str(s["lidar_records"]),
            str(s["lidar_files_present"]),
            str(s["lidar_files_missing"]),
        )
    console.print(table)
    classes = Table(title="annotations per class")
    classes.add_column("category")
    classes.add_column("boxes", justify="right")
    for name, count in report["annotations"].items():  # type: ignore[attr-defined]
        classes.add_row(name, str(count))
    console.print(classes)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``dogm info``."""
    app.command("info")(handle_errors(info))
