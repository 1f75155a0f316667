"""Shared fixtures: the synthetic worlds, the small preprocess config, the reference store and
the optional real scene (the data itself is made in tests/fixtures/)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.fixtures.cli import run_cli
from tests.fixtures.worlds import (
    REAL_DATAROOT,
    REAL_VERSION,
    SYNTH_VERSION,
    small_config_file,
    synthetic_world,
)


@pytest.fixture(scope="session")
def synth_dataroot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``one-scene-6s`` world: one 6 s scene (20 Hz LiDAR, small cameras)."""
    return synthetic_world("one-scene-6s", tmp_path_factory).dataroot


@pytest.fixture(scope="session")
def real_dataroot() -> Path:
    """../shared/nuscenes-real when present, else the test is skipped."""
    if not (REAL_DATAROOT / REAL_VERSION / "scene.json").exists():
        pytest.skip("../shared/nuscenes-real is absent")
    return REAL_DATAROOT


@pytest.fixture(scope="session")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``two-scenes-4s`` world (preprocess and store tests)."""
    return synthetic_world("two-scenes-4s", tmp_path_factory).dataroot


@pytest.fixture(scope="session")
def config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small preprocess config file of the tests."""
    return small_config_file(tmp_path_factory.mktemp("cfg"))


@pytest.fixture(scope="session")
def reference(world: Path, config: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``world`` preprocessed with ``config``: the reference store (read it, never write it)."""
    out = tmp_path_factory.mktemp("ref") / "store.zarr"
    result = run_cli(
        "preprocess", world, "--version", SYNTH_VERSION, "--out", out, "--config", config
    )
    assert result.exit_code == 0, result.output
    return out
