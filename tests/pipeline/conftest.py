"""Fixtures of the preprocess tests: a 2-scene synthetic world, a small config, a reference store."""

from __future__ import annotations

from pathlib import Path

import pytest
from preprocess_helpers import run_cli

from tests.fixtures.worlds import SYNTH_VERSION, small_config_file, synthetic_world


@pytest.fixture(scope="session")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``two-scenes-4s`` world."""
    return synthetic_world("two-scenes-4s", tmp_path_factory).dataroot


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
