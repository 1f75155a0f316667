"""The reader on a generated world: 20 Hz sweeps, keyframes among them, poses, boxes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dogm_pipeline.errors import DataRootError
from dogm_pipeline.sensors import NuScenesReader, load_lidar_points
from tests.fixtures.worlds import SYNTH_VERSION


@pytest.fixture(scope="module")
def reader(synth_dataroot: Path) -> NuScenesReader:
    return NuScenesReader(synth_dataroot, SYNTH_VERSION)


def test_sweeps_at_20hz_with_keyframes_among_them(reader: NuScenesReader) -> None:
    scene = reader.scene(reader.scene_names()[0])
    assert scene.lidar_rate == "sweeps"
    stamps = np.array([s.timestamp_us for s in scene.lidar])
    np.testing.assert_allclose(np.diff(stamps), 50_000, atol=2_000)
    key_tokens = {kf.lidar.token for kf in scene.keyframes}
    flags = [s.token in key_tokens for s in scene.lidar]
    assert flags == [s.is_key_frame for s in scene.lidar]
    assert sum(flags) == len(scene.keyframes) >= 12
    np.testing.assert_allclose(
        np.diff([kf.timestamp_us for kf in scene.keyframes]), 500_000, atol=5_000
    )


def test_every_sweep_loads(reader: NuScenesReader) -> None:
    scene = reader.scene(reader.scene_names()[0])
    sizes = [len(load_lidar_points(s)) for s in scene.lidar[::10]]
    assert min(sizes) > 10_000


def test_keyframes_mode_and_box_velocity(reader: NuScenesReader) -> None:
    scene = reader.scene(reader.scene_names()[0], lidar_rate="keyframes")
    assert scene.lidar_rate == "keyframes" and len(scene.lidar) == len(scene.keyframes)
    speeds = [
        float(np.linalg.norm(b.velocity_world_mps))
        for kf in scene.keyframes[1:-1]
        for b in kf.boxes
        if b.category_name.startswith("vehicle.") and "vehicle.moving" in b.attribute_names
    ]
    assert speeds and max(speeds) > 2.0


def test_boxes_carry_the_visibility_level_of_their_token(reader: NuScenesReader) -> None:
    import json

    anns = json.loads((reader.dataroot / SYNTH_VERSION / "sample_annotation.json").read_text())
    token_of = {a["token"]: a["visibility_token"] for a in anns}
    scene = reader.scene(reader.scene_names()[0], lidar_rate="keyframes")
    boxes = [b for kf in scene.keyframes for b in kf.boxes]
    assert boxes and all(b.visibility_level == int(token_of[b.token]) for b in boxes)
    assert {b.visibility_level for b in boxes} >= {1, 4}  # occluded ones and clear ones


def test_sweeps_mode_stops_at_first_missing_sweep(synth_dataroot: Path, tmp_path: Path) -> None:
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(synth_dataroot, root, ignore=shutil.ignore_patterns("CAM_*"))
    reader = NuScenesReader(root, SYNTH_VERSION)
    scene = reader.scene(reader.scene_names()[0])
    victim = scene.lidar[3]
    assert not victim.is_key_frame
    victim_path = victim.path
    assert victim_path.is_relative_to(root.resolve())
    victim_path.unlink()
    with pytest.raises(DataRootError, match=victim_path.name):
        reader.scene(scene.name, lidar_rate="sweeps")
    assert reader.scene(scene.name).lidar_rate == "keyframes"
