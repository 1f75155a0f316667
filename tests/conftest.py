"""Shared fixtures: seeded synthetic nuScenes-format worlds and the optional real scene."""

from __future__ import annotations

from pathlib import Path

import pytest

REAL_DATAROOT = Path(__file__).resolve().parents[1].parent / "shared" / "nuscenes-real"
REAL_VERSION = "v1.0-extract"
SYNTH_VERSION = "v1.0-synthetic"


@pytest.fixture(scope="session")
def synth_dataroot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One 6 s synthetic scene (20 Hz LiDAR, small cameras), made once per test worker."""
    from dogm_pipeline.synthetic import SynthConfig, write_world

    out = tmp_path_factory.mktemp("synth_world")
    write_world(out, SynthConfig(num_scenes=1, duration_s=6.0, seed=7, camera_scale=0.1))
    return out


@pytest.fixture(scope="session")
def real_dataroot() -> Path:
    """../shared/nuscenes-real when present, else the test is skipped."""
    if not (REAL_DATAROOT / REAL_VERSION / "scene.json").exists():
        pytest.skip("../shared/nuscenes-real is absent")
    return REAL_DATAROOT
