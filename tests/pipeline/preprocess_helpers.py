"""Shared helpers of the preprocess tests: CLI runs, shadow dataroots, store comparison
(the worlds and the small config are in tests/fixtures/worlds.py)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import zarr
from typer.testing import CliRunner

from cli.app import app


def run_cli(*args: str | Path):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def shadow_dataroot(
    src: Path,
    dst: Path,
    *,
    replace: dict[str, bytes | None] | None = None,
    drop_tables: tuple[str, ...] = (),
) -> Path:
    """A dataroot of symlinks to ``src`` except the files in ``replace`` (relative path ->
    new bytes, or None to leave the file out) and the tables in ``drop_tables``."""
    replace = replace or {}
    for root, _dirs, files in os.walk(src):
        rel = Path(root).relative_to(src)
        (dst / rel).mkdir(parents=True, exist_ok=True)
        for f in files:
            key = (rel / f).as_posix()
            if key in replace:
                if replace[key] is not None:
                    (dst / rel / f).write_bytes(replace[key])  # type: ignore[arg-type]
                continue
            if rel.name.startswith("v1.0-") and f[:-5] in drop_tables:
                continue
            os.symlink(Path(root) / f, dst / rel / f)
    return dst


def keyframe_lidar_file(
    dataroot: Path, version: str, scene_index: int = 0, keyframe: int = 3
) -> str:
    from dogm_pipeline.sensors import NuScenesReader

    reader = NuScenesReader(dataroot, version)
    name = reader.scene_names()[scene_index]
    path = reader.scene(name, lidar_rate="keyframes").keyframes[keyframe].lidar.path
    return Path(path).resolve().relative_to(Path(dataroot).resolve()).as_posix()


def store_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of a store (windows and scenes) keyed by its path."""
    out: dict[str, np.ndarray] = {}
    root = zarr.open_group(str(path), mode="r")
    for name, arr in root["windows"].arrays():  # type: ignore[union-attr]
        out[f"windows/{name}"] = np.asarray(arr[...])
    for scene, group in root["scenes"].groups():  # type: ignore[union-attr]
        for name, arr in group.arrays():
            out[f"scenes/{scene}/{name}"] = np.asarray(arr[...])
    return out


def assert_same_arrays(a: Path, b: Path) -> None:
    x, y = store_arrays(a), store_arrays(b)
    assert sorted(x) == sorted(y)
    for key in x:
        np.testing.assert_array_equal(x[key], y[key], err_msg=key)
