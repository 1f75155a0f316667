"""A tiny store for the predictor's end-to-end tests (one 4 s synthetic scene, 3 windows)."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner


def make_tiny_store(root: Path) -> Path:
    """Write a synthetic world under ``root`` and preprocess it with fast filter settings."""
    from cli.app import app
    from dogm_pipeline.filter.config import FilterConfig
    from dogm_pipeline.synthetic import SynthConfig, write_world

    world = root / "world"
    write_world(world, SynthConfig(num_scenes=1, duration_s=4.0, seed=3, camera_scale=0.05))
    cfg = root / "config.json"
    cfg.write_text(
        json.dumps({"filter": FilterConfig.small().to_dict(), "lidar_rate": "keyframes"})
    )
    out = root / "store.zarr"
    args = ["preprocess", str(world), "--version", "v1.0-synthetic", "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--config", str(cfg)])
    assert result.exit_code == 0, result.output
    return out
