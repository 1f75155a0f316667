"""The reader on the real scene (when present) and on bad dataroots."""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from dogm_pipeline.errors import DataRootError, SensorDataError
from dogm_pipeline.sensors import (
    NuScenesReader,
    check_dataroot,
    load_lidar_points,
    read_lidar_file,
    scene_split,
)
from dogm_pipeline.sensors.layout import TABLES
from dogm_pipeline.sensors.splits import hashed_split
from tests.fixtures.worlds import REAL_VERSION, SYNTH_VERSION

runner = CliRunner()


@pytest.fixture(scope="module")
def real_reader(real_dataroot: Path) -> NuScenesReader:
    return NuScenesReader(real_dataroot, REAL_VERSION)


def test_real_scene_keyframes_only(real_reader: NuScenesReader, caplog) -> None:
    scene = real_reader.scene("scene-0916")
    assert len(scene.keyframes) == 41
    # the extract has no sweep files: auto falls back to keyframes
    assert scene.lidar_rate == "keyframes"
    assert [s.token for s in scene.lidar] == [kf.lidar.token for kf in scene.keyframes]
    stamps = [kf.timestamp_us for kf in scene.keyframes]
    assert stamps == sorted(stamps)
    points = load_lidar_points(scene.lidar[0])
    assert points.dtype == np.float32 and points.shape[1] == 5 and 30_000 < len(points) < 40_000
    # ego_from_lidar: LIDAR_TOP is ~1.84 m above the ego origin
    assert 1.7 < scene.lidar[0].ego_from_lidar[2, 3] < 2.0
    # boxes carry the devkit's velocity; moving cars have a finite one
    moving = [
        b
        for kf in scene.keyframes
        for b in kf.boxes
        if "vehicle.moving" in b.attribute_names and np.isfinite(b.velocity_world_mps).all()
    ]
    assert moving and max(np.linalg.norm(b.velocity_world_mps) for b in moving) > 1.0
    # the visibility levels of the scene's 2424 annotations, as its table counts them
    levels = Counter(b.visibility_level for kf in scene.keyframes for b in kf.boxes)
    assert levels == {1: 806, 2: 424, 3: 562, 4: 632}


def test_real_points_match_devkit(real_reader: NuScenesReader) -> None:
    from nuscenes.utils.data_classes import LidarPointCloud

    sweep = real_reader.scene("scene-0916").lidar[3]
    ours = load_lidar_points(sweep)
    theirs = LidarPointCloud.from_file(str(sweep.path)).points.T
    np.testing.assert_array_equal(ours[:, :4], theirs)


def test_real_sweeps_mode_names_first_missing_file(real_reader: NuScenesReader) -> None:
    with pytest.raises(DataRootError, match=r"LIDAR_TOP files are missing, the first .*pcd\.bin"):
        real_reader.scene("scene-0916", lidar_rate="sweeps")


def test_real_cameras(real_reader: NuScenesReader) -> None:
    kf = real_reader.scene("scene-0916").keyframes[0]
    cams = real_reader.cameras(kf.sample_token)
    assert [c.channel for c in cams][0] == "CAM_FRONT" and len(cams) == 6
    image = real_reader.load_image(cams[0])
    assert image.shape == (900, 1600, 3)
    assert cams[0].intrinsics.shape == (3, 3)


def test_real_split_is_official_val(real_reader: NuScenesReader) -> None:
    assert real_reader.split_of_scene("scene-0916") == "val"


def test_split_rules() -> None:
    assert scene_split("v1.0-mini", "scene-0916") == "mini_val"
    assert scene_split("v1.0-trainval", "scene-0001") == "train"
    assert scene_split("v1.0-synthetic", "synth-0003") == hashed_split("synth-0003")
    names = [f"synth-{i:04d}" for i in range(200)]
    frac = np.mean([hashed_split(n) == "val" for n in names])
    assert 0.1 < frac < 0.3
    # a held-out name is val whatever its hash; official names keep their official split
    assert hashed_split("synth-val-0001") == "train"
    assert scene_split("v1.0-synthetic", "synth-val-0001") == "val"
    assert scene_split("v1.0-extract", "scene-0001") == "train"


def _copy_tables(src: Path, dst: Path) -> Path:
    (dst / REAL_VERSION).mkdir(parents=True)
    for table in TABLES:
        shutil.copy(src / REAL_VERSION / f"{table}.json", dst / REAL_VERSION / f"{table}.json")
    shutil.copytree(src / "maps", dst / "maps")
    return dst


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda root: shutil.rmtree(root), r"dataroot .* does not exist"),
        (lambda root: shutil.rmtree(root / REAL_VERSION), r"version 'v1.0-extract' not found"),
        (
            lambda root: (root / REAL_VERSION / "ego_pose.json").unlink(),
            r"table .*ego_pose.json is missing",
        ),
        (
            lambda root: (root / REAL_VERSION / "scene.json").write_text("{not json"),
            r"not valid JSON",
        ),
    ],
)
def test_bad_dataroot(real_dataroot: Path, tmp_path: Path, mutate, message: str) -> None:
    root = _copy_tables(real_dataroot, tmp_path / "root")
    mutate(root)
    with pytest.raises(DataRootError, match=message):
        NuScenesReader(root, REAL_VERSION)


def test_check_dataroot_lists_versions(tmp_path: Path) -> None:
    (tmp_path / "v1.0-mini").mkdir()
    with pytest.raises(DataRootError, match="versions found there: v1.0-mini"):
        check_dataroot(tmp_path, "v1.0-trainval")


def test_unknown_scene(real_reader: NuScenesReader) -> None:
    with pytest.raises(DataRootError, match="scene 'scene-9999' is not in v1.0-extract"):
        real_reader.scene("scene-9999")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "is empty"),
        (np.zeros((10, 5), np.float32).tobytes()[:-3], "is truncated"),
        (np.full((4, 5), np.nan, np.float32).tobytes(), "4 points with NaN"),
    ],
)
def test_bad_point_files(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "x.pcd.bin"
    path.write_bytes(content)
    with pytest.raises(SensorDataError, match=message):
        read_lidar_file(path, token="abc")


def test_missing_point_file(tmp_path: Path) -> None:
    with pytest.raises(SensorDataError, match=r"missing.pcd.bin \(sample_data tok\) is missing"):
        read_lidar_file(tmp_path / "missing.pcd.bin", token="tok")


def test_synthetic_scenes_get_the_hashed_split(synth_dataroot: Path) -> None:
    reader = NuScenesReader(synth_dataroot, SYNTH_VERSION)
    name = reader.scene_names()[0]
    assert name.startswith("synth-")
    assert reader.split_of_scene(name) == hashed_split(name)
