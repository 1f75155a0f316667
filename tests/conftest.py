"""Shared fixtures: the synthetic world most tests read and the optional real scene (the data
itself is made in tests/fixtures/worlds.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.fixtures.worlds import REAL_DATAROOT, REAL_VERSION, synthetic_world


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
