"""``dogm info``: what a dataroot holds."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import typer
from rich.table import Table

from cli.common import console, handle_errors
from dogm_pipeline.sensors import NuScenesReader


def dataroot_info(dataroot: Path, version: str) -> dict[str, object]:
    """Scenes, keyframes, LiDAR records present/missing and annotations per class."""
    reader = NuScenesReader(dataroot, version)
    scenes = [reader.scene_info(name) for name in reader.scene_names()]
    per_class: Counter[str] = Counter()
    for s in scenes:
        per_class.update(s.annotations)
    return {
        "dataroot": str(reader.dataroot),
        "version": version,
        "scenes": [
            {
                "name": s.name,
                "split": s.split,
                "keyframes": s.keyframes,
                "lidar_records": s.lidar_sweeps,
                "lidar_files_present": s.lidar_files_present,
                "lidar_files_missing": s.lidar_sweeps - s.lidar_files_present,
            }
            for s in scenes
        ],
        "keyframes": sum(s.keyframes for s in scenes),
        "lidar_records": sum(s.lidar_sweeps for s in scenes),
        "lidar_files_present": sum(s.lidar_files_present for s in scenes),
        "annotations": dict(sorted(per_class.items())),
    }


def info(
    dataroot: Path = typer.Argument(..., help="nuScenes dataroot (holds <version>/, samples/)."),
    version: str = typer.Option("v1.0-mini", "--version", help="Table folder, e.g. v1.0-trainval."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Scenes, keyframes, LiDAR sweeps present and missing, annotations per class."""
    report = dataroot_info(dataroot, version)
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
