"""Bad input to dogm preprocess: each gives one clear message naming the file or table."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from dogm_pipeline.errors import PreprocessError, SensorDataError
from dogm_pipeline.preprocess import PreprocessConfig, preprocess
from dogm_pipeline.sensors import NuScenesReader, load_lidar_points
from tests.fixtures.cli import run_cli
from tests.fixtures.dataroots import keyframe_lidar_file, shadow_dataroot
from tests.fixtures.worlds import SMALL_FILTER, SMALL_LIDAR_RATE, SYNTH_VERSION, small_config_file


def _nan_cloud() -> bytes:
    pts = np.ones((100, 5), np.float32)
    pts[10, 1] = np.nan
    return pts.tobytes()


def _sweep_of(root: Path, rel: str):
    reader = NuScenesReader(root, SYNTH_VERSION)
    scene = reader.scene(reader.scene_names()[0], lidar_rate="keyframes")
    return next(k.lidar for k in scene.keyframes if k.lidar.path.name == Path(rel).name)


CASES = {
    "truncated": (b"\x00" * 22, "is truncated: 22 bytes"),
    "missing": (None, "is missing"),
    "nan": (_nan_cloud(), "1 points with NaN or inf"),
    "empty": (b"", "is empty"),
}


@pytest.fixture(scope="module")
def bad_file(synth_dataroot: Path) -> str:
    return keyframe_lidar_file(synth_dataroot, SYNTH_VERSION, keyframe=2)


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_point_cloud_is_named(
    case: str, synth_dataroot: Path, bad_file: str, tmp_path: Path
) -> None:
    content, message = CASES[case]
    root = shadow_dataroot(synth_dataroot, tmp_path / "root", replace={bad_file: content})
    out = tmp_path / "store.zarr"
    result = run_cli(
        "preprocess",
        root,
        "--version",
        SYNTH_VERSION,
        "--out",
        out,
        "--config",
        small_config_file(tmp_path),
    )
    assert result.exit_code == 1
    lines = [line for line in result.output.splitlines() if "error:" in line]
    assert len(lines) == 1, result.output
    text = " ".join(result.output.split())
    assert Path(bad_file).name in text and message in text, result.output
    assert "Traceback" not in result.output
    if case == "missing":  # a keyframe's file: no rate does without it, none is suggested
        assert "every LiDAR rate reads the keyframes' files" in text
        assert "--lidar-rate keyframes" not in text and "lidar_rate=" not in text
    # nothing looks complete after the failure
    assert run_cli("validate", out).exit_code == 1


def test_library_raises_sensor_data_error(
    synth_dataroot: Path, bad_file: str, tmp_path: Path
) -> None:
    root = shadow_dataroot(synth_dataroot, tmp_path / "root", replace={bad_file: b"\x00" * 22})
    cfg = PreprocessConfig(filter=SMALL_FILTER, lidar_rate=SMALL_LIDAR_RATE, semantics="gt")
    with pytest.raises(PreprocessError, match=r"scene \S+ failed: LiDAR file .* is truncated"):
        preprocess(root, SYNTH_VERSION, tmp_path / "s.zarr", cfg)
    # the reader's own error type, for library users
    with pytest.raises(SensorDataError, match="truncated"):
        load_lidar_points(_sweep_of(root, bad_file))


@pytest.mark.parametrize("table", ["sample_annotation", "ego_pose"])
def test_missing_table_is_named(table: str, synth_dataroot: Path, tmp_path: Path) -> None:
    root = shadow_dataroot(synth_dataroot, tmp_path / "root", drop_tables=(table,))
    result = run_cli("preprocess", root, "--version", SYNTH_VERSION, "--out", tmp_path / "s.zarr")
    assert result.exit_code == 1
    assert f"{table}.json" in " ".join(result.output.split()), result.output
    assert not (tmp_path / "s.zarr").exists()


def test_store_of_another_schema_version_is_refused(synth_dataroot: Path, tmp_path: Path) -> None:
    out = tmp_path / "s.zarr"
    out.mkdir()
    (out / "zarr.json").write_text(
        '{"zarr_format": 3, "node_type": "group", "attributes": {"schema_version": "0"}}'
    )
    result = run_cli(
        "preprocess",
        synth_dataroot,
        "--version",
        SYNTH_VERSION,
        "--out",
        out,
        "--config",
        small_config_file(tmp_path),
    )
    assert result.exit_code == 1
    text = " ".join(result.output.split())
    assert (
        f"store {out} has schema version '0'; this code reads and writes '1'" in text
        and "--overwrite" in text
    )
    shutil.rmtree(out)


def test_bad_options_are_named(synth_dataroot: Path, tmp_path: Path) -> None:
    args = ("preprocess", synth_dataroot, "--version", SYNTH_VERSION, "--out", tmp_path / "s.zarr")
    for extra, message in (
        (("--semantics", "radar"), "'lss', 'none'], got 'radar'"),
        (("--flow", "optical"), "flow_mode must be 'centroid' or 'rigid'"),
        (("--scenes", "scene-9999"), "scenes ['scene-9999'] are not in"),
        (("--config", tmp_path / "nope.json"), "does not exist"),
        (("--workers", "0"), "--workers must be >= 1"),
    ):
        result = run_cli(*args, *extra)
        assert result.exit_code == 1 and message in " ".join(result.output.split()), (
            extra,
            result.output,
        )
