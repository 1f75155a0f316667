"""Fixtures of the preprocess tests: a 2-scene synthetic world, a small config, a reference store."""

from __future__ import annotations

from pathlib import Path

import pytest
from preprocess_helpers import SYNTH_VERSION, run_cli, small_config_file


@pytest.fixture(scope="session")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from dogm_pipeline.synthetic import SynthConfig, write_world

    out = tmp_path_factory.mktemp("world2")
    write_world(out, SynthConfig(num_scenes=2, duration_s=4.0, seed=3, camera_scale=0.05))
    return out


@pytest.fixture(scope="session")
def config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return small_config_file(tmp_path_factory.mktemp("cfg"))


@pytest.fixture(scope="session")
def reference(world: Path, config: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "store.zarr"
    result = run_cli(
        "preprocess", world, "--version", SYNTH_VERSION, "--out", out, "--config", config
    )
    assert result.exit_code == 0, result.output
    return out
