"""Malformed table records and files: ``dogm preprocess`` ends with one line that names the
table, the token and the field (exit 1, no traceback), commits nothing, and leaves the
dataroot as it was. Each case edits a copy of the tables of a synthetic world (or of the
real scene, when present) and preprocesses one scene: the reader fails before any filtering.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from dogm_pipeline.errors import SensorDataError
from dogm_pipeline.sensors import CameraFrame, NuScenesReader
from tests.fixtures.cli import error_line, run_cli
from tests.fixtures.dataroots import (
    Tables,
    edited_dataroot,
    keyframe_lidar_record,
    record,
    scene_samples,
    shadow_dataroot,
    tree_state,
)
from tests.fixtures.worlds import REAL_VERSION, SYNTH_VERSION

SCENE = "synth-0001"
DEAD = "dead" * 8

Edit = Callable[[Tables], list[str]]


def _lidar(tables: Tables, keyframe: int, scene: str = SCENE) -> dict:
    return keyframe_lidar_record(tables, scene_samples(tables, scene)[keyframe]["token"])


def _ego_pose(tables: Tables, keyframe: int = 1) -> dict:
    return record(tables, "ego_pose", _lidar(tables, keyframe)["ego_pose_token"])


def _lidar_calibration(tables: Tables) -> dict:
    return record(tables, "calibrated_sensor", _lidar(tables, 0)["calibrated_sensor_token"])


def zero_ego_quaternion(t: Tables) -> list[str]:
    pose = _ego_pose(t)
    pose["rotation"] = [0.0, 0.0, 0.0, 0.0]
    return [f"ego_pose {pose['token']}: rotation", "is not a unit quaternion (norm 0)"]


def nan_ego_quaternion(t: Tables) -> list[str]:
    pose = _ego_pose(t)
    pose["rotation"] = [math.nan, 0.0, 0.0, 1.0]
    return [f"ego_pose {pose['token']}: rotation", "is not 4 finite numbers"]


def zero_lidar_calibration(t: Tables) -> list[str]:
    calib = _lidar_calibration(t)
    calib["rotation"] = [0.0, 0.0, 0.0, 0.0]
    return [f"calibrated_sensor {calib['token']}: rotation", "not a unit quaternion"]


def unnormalised_quaternion(t: Tables) -> list[str]:
    pose = _ego_pose(t, 2)
    pose["rotation"] = [1.1 * q for q in pose["rotation"]]
    return [f"ego_pose {pose['token']}", "not a unit quaternion (norm 1.1)"]


def three_number_rotation(t: Tables) -> list[str]:
    calib = _lidar_calibration(t)
    calib["rotation"] = calib["rotation"][:3]
    return [f"calibrated_sensor {calib['token']}: rotation", "is not 4 finite numbers"]


def nan_translation(t: Tables) -> list[str]:
    pose = _ego_pose(t)
    pose["translation"] = [math.nan, 0.0, 0.0]
    return [f"ego_pose {pose['token']}: translation", "is not 3 finite numbers"]


def filename_up_and_out(t: Tables) -> list[str]:
    sd = _lidar(t, 1)
    sd["filename"] = "../" + sd["filename"]
    return [f"sample_data {sd['token']}: filename '../samples", "lies outside the dataroot"]


def absolute_filename(t: Tables) -> list[str]:
    sd = _lidar(t, 2)
    sd["filename"] = "/etc/passwd"
    return [f"sample_data {sd['token']}: filename '/etc/passwd' lies outside the dataroot"]


def repeated_scene_name(t: Tables) -> list[str]:
    first, second = t["scene"][0], t["scene"][1]
    second["name"] = first["name"]
    return [f"scene name '{SCENE}'", f"{first['token']} and {second['token']}", "must be unique"]


def dangling_ego_pose_token(t: Tables) -> list[str]:
    sd = _lidar(t, 1)
    sd["ego_pose_token"] = DEAD
    return [
        f"ego_pose '{DEAD}' is not in ego_pose.json",
        f"sample_data {sd['token']} field ego_pose_token",
    ]


def dangling_calibration_token(t: Tables) -> list[str]:
    # the devkit itself follows this link while loading: the error comes from its index
    sd = _lidar(t, 1)
    sd["calibrated_sensor_token"] = DEAD
    return [f"token '{DEAD}' is not in any table", f"sample_data {sd['token']} field"]


def keyframes_out_of_order(t: Tables) -> list[str]:
    samples = scene_samples(t, SCENE)
    samples[3]["timestamp"] = samples[1]["timestamp"]
    return [f"sample {samples[3]['token']} has timestamp", f"before it ({samples[2]['token']}"]


def sweeps_out_of_order(t: Tables) -> list[str]:
    first = _lidar(t, 0)
    sweep = record(t, "sample_data", first["next"])
    sweep["timestamp"] = first["timestamp"] - 1
    return [f"sample_data {sweep['token']} (LIDAR_TOP) has timestamp", first["token"]]


def samples_in_a_loop(t: Tables) -> list[str]:
    samples = scene_samples(t, SCENE)
    samples[-1]["next"] = samples[2]["token"]
    return [f"scene {SCENE}: sample {samples[2]['token']} comes twice", "loops"]


def _annotation(t: Tables, keyframe: int) -> dict:
    sample = scene_samples(t, SCENE)[keyframe]["token"]
    return next(a for a in t["sample_annotation"] if a["sample_token"] == sample)


def box_of_zero_size(t: Tables) -> list[str]:
    ann = _annotation(t, 2)
    ann["size"] = [0.0, 4.0, 1.5]
    return [f"sample_annotation {ann['token']}: size", "3 positive lengths"]


def box_nan_rotation(t: Tables) -> list[str]:
    ann = _annotation(t, 4)
    ann["rotation"] = [math.nan] * 4
    return [f"sample_annotation {ann['token']}: rotation", "not 4 finite numbers"]


def dangling_annotation_link(t: Tables) -> list[str]:
    ann = _annotation(t, 3)
    ann["prev"] = DEAD
    return [f"sample_annotation '{DEAD}' is not in", f"sample_annotation {ann['token']} field prev"]


#: case -> (edit, the store is not even created: the failure comes while planning)
CASES: dict[str, tuple[Edit, bool]] = {
    "zero ego-pose quaternion": (zero_ego_quaternion, False),
    "NaN ego-pose quaternion": (nan_ego_quaternion, False),
    "zero LIDAR_TOP calibration quaternion": (zero_lidar_calibration, False),
    "quaternion far from unit norm": (unnormalised_quaternion, False),
    "rotation of three numbers": (three_number_rotation, False),
    "NaN ego translation": (nan_translation, False),
    "sample_data filename with ../": (filename_up_and_out, False),
    "absolute sample_data filename": (absolute_filename, False),
    "two scenes with one name": (repeated_scene_name, True),
    "ego_pose token that no record has": (dangling_ego_pose_token, False),
    "calibrated_sensor token that no record has": (dangling_calibration_token, True),
    "keyframe timestamps out of order": (keyframes_out_of_order, True),
    "LiDAR sweep timestamps out of order": (sweeps_out_of_order, False),
    "sample next links in a loop": (samples_in_a_loop, True),
    "box of zero size": (box_of_zero_size, False),
    "box with a NaN rotation": (box_nan_rotation, False),
    "box whose prev link leads nowhere": (dangling_annotation_link, False),
}


def _preprocess(root: Path, version: str, out: Path, config: Path, scene: str):  # type: ignore[no-untyped-def]
    args = ("preprocess", root, "--version", version, "--out", out, "--config", config)
    return run_cli(*args, "--scenes", scene)


@pytest.mark.parametrize("case", list(CASES))
def test_bad_record_is_named(case: str, world: Path, config: Path, tmp_path: Path) -> None:
    edit, before_store = CASES[case]
    expected: list[str] = []
    root = edited_dataroot(
        world, tmp_path / "root", SYNTH_VERSION, lambda t: expected.extend(edit(t))
    )
    inputs = tree_state(root)
    out = tmp_path / "s.zarr"
    line = error_line(_preprocess(root, SYNTH_VERSION, out, config, SCENE), *expected)
    assert "(use --keep-going to skip it)" in line or before_store
    assert tree_state(root) == inputs  # the input is untouched
    if before_store:
        assert not out.exists()
    else:  # the store holds no committed scene: nothing looks complete
        assert not (out / "scenes" / SCENE).exists()
        assert run_cli("validate", out).exit_code == 1


def test_the_good_scene_lands_beside_a_bad_one(world: Path, config: Path, tmp_path: Path) -> None:
    expected: list[str] = []
    root = edited_dataroot(
        world, tmp_path / "root", SYNTH_VERSION, lambda t: expected.extend(nan_ego_quaternion(t))
    )
    out = tmp_path / "s.zarr"
    args = ("preprocess", root, "--version", SYNTH_VERSION, "--out", out, "--config", config)
    result = run_cli(*args, "--keep-going", "--json")
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    report = result.output[result.output.index("{") :]
    assert '"written": [\n    "synth-0002"\n  ]' in report and all(f in report for f in expected)
    assert (out / "scenes" / "synth-0002").is_dir() and not (out / "scenes" / SCENE).exists()
    problems = run_cli("validate", out, "--json").output
    assert f"scenes/{SCENE}" in problems and "synth-0002" not in problems


def test_zero_lidar_calibration_on_the_real_scene(
    real_dataroot: Path, config: Path, tmp_path: Path
) -> None:
    def edit(t: Tables) -> None:
        for calib in t["calibrated_sensor"]:
            sensor = record(t, "sensor", calib["sensor_token"])
            if sensor["channel"] == "LIDAR_TOP":
                calib["rotation"] = [0.0, 0.0, 0.0, 0.0]
                expected.append(f"calibrated_sensor {calib['token']}: rotation")

    expected: list[str] = []
    root = edited_dataroot(real_dataroot, tmp_path / "root", REAL_VERSION, edit)
    result = _preprocess(root, REAL_VERSION, tmp_path / "s.zarr", config, "scene-0916")
    error_line(result, expected[0], "not a unit quaternion")


@pytest.mark.parametrize("case", ["truncated table", "dataroot is a file"])
def test_bad_dataroot_files_are_named(case: str, world: Path, config: Path, tmp_path: Path) -> None:
    if case == "truncated table":
        table = f"{SYNTH_VERSION}/sample_annotation.json"
        text = (world / table).read_bytes()
        root = shadow_dataroot(world, tmp_path / "root", replace={table: text[: len(text) // 2]})
        expected = [f"table {root / table} is not valid JSON", "re-extract it"]
    else:
        root = tmp_path / "root.json"
        root.write_text("{}")
        expected = [f"dataroot {root} is a file, not a folder"]
    out = tmp_path / "s.zarr"
    error_line(_preprocess(root, SYNTH_VERSION, out, config, SCENE), *expected)
    assert not out.exists()


def _camera(root: Path) -> tuple[NuScenesReader, CameraFrame]:
    reader = NuScenesReader(root, SYNTH_VERSION)
    keyframe = reader.scene(SCENE, lidar_rate="keyframes").keyframes[1]
    return reader, reader.cameras(keyframe.sample_token)[0]


@pytest.mark.parametrize("case", ["cut short", "another size"])
def test_a_bad_camera_jpeg_is_named(case: str, world: Path, tmp_path: Path) -> None:
    reader, frame = _camera(world)
    assert reader.load_image(frame).shape == (frame.height_px, frame.width_px, 3)
    rel = frame.path.relative_to(reader.dataroot).as_posix()
    data = frame.path.read_bytes()
    if case == "cut short":
        content, message = data[: len(data) * 2 // 3], r"\) is truncated \(\d+ bytes"
    else:
        content = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
        message = r"\) is 8 x 8 px, its record says"
    reader, frame = _camera(shadow_dataroot(world, tmp_path / "root", replace={rel: content}))
    with pytest.raises(
        SensorDataError, match=rf"{frame.path.name} \(sample_data {frame.token}{message}"
    ):
        reader.load_image(frame)
