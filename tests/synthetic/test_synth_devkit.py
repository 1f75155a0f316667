"""A generated world, read back with the official nuscenes-devkit."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from nuscenes.nuscenes import NuScenes  # noqa: E402
from nuscenes.utils.data_classes import LidarPointCloud  # noqa: E402
from nuscenes.utils.geometry_utils import BoxVisibility, view_points  # noqa: E402
from pyquaternion import Quaternion  # noqa: E402

from dogm_pipeline.sensors.layout import TABLES  # noqa: E402
from dogm_pipeline.synthetic import (  # noqa: E402
    TRUTH_DIR,
    VERSION,
    ground_height_m,
    read_truth,
)
from tests.fixtures.worlds import WORLDS, synthetic_world  # noqa: E402

CFG = WORLDS["devkit-4s"]


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    built = synthetic_world("devkit-4s", tmp_path_factory)
    return built.dataroot, list(built.scene_names)


@pytest.fixture(scope="module")
def nusc(world: tuple[Path, list[str]]) -> NuScenes:
    return NuScenes(version=VERSION, dataroot=str(world[0]), verbose=False)


@pytest.fixture(scope="module")
def truth(world: tuple[Path, list[str]]) -> dict[str, np.ndarray]:
    out, names = world
    return read_truth(out, names[0])


def test_tables_and_scene(nusc: NuScenes, world: tuple[Path, list[str]]) -> None:
    assert world[1] == ["synth-0001"]
    for name in TABLES:
        assert len(getattr(nusc, name)) > 0, name
    nusc.list_scenes()
    scene = nusc.scene[0]
    assert scene["nbr_samples"] == CFG.num_keyframes == 9
    sample = nusc.get("sample", scene["first_sample_token"])
    count = 1
    while sample["next"]:
        nxt = nusc.get("sample", sample["next"])
        assert nxt["prev"] == sample["token"]
        assert nxt["timestamp"] - sample["timestamp"] == 500_000
        sample = nxt
        count += 1
    assert count == 9 and sample["token"] == scene["last_sample_token"]
    assert set(nusc.sample[0]["data"]) == {
        "LIDAR_TOP",
        "CAM_FRONT",
        "CAM_FRONT_RIGHT",
        "CAM_BACK_RIGHT",
        "CAM_BACK",
        "CAM_BACK_LEFT",
        "CAM_FRONT_LEFT",
    }


def test_every_lidar_file_loads_with_25k_to_40k_points(nusc: NuScenes) -> None:
    sd = nusc.get("sample_data", nusc.sample[0]["data"]["LIDAR_TOP"])
    chain = [sd]
    while sd["next"]:
        sd = nusc.get("sample_data", sd["next"])
        chain.append(sd)
    assert len(chain) == CFG.num_sweeps == 81
    for i, rec in enumerate(chain):
        assert rec["is_key_frame"] == (i % 10 == 0)
        assert rec["filename"].startswith("samples/" if i % 10 == 0 else "sweeps/")
        assert rec["filename"].endswith(".pcd.bin")
        if i:
            assert rec["timestamp"] - chain[i - 1]["timestamp"] == 50_000
        pc = LidarPointCloud.from_file(str(Path(nusc.dataroot) / rec["filename"]))
        assert 25_000 <= pc.nbr_points() <= 40_000, (rec["filename"], pc.nbr_points())
        assert nusc.get("ego_pose", rec["ego_pose_token"])["timestamp"] == rec["timestamp"]
    raw = np.fromfile(Path(nusc.dataroot) / chain[0]["filename"], dtype=np.float32).reshape(-1, 5)
    assert set(np.unique(raw[:, 4]).astype(int)) <= set(range(32))
    assert 0 <= raw[:, 3].min() and raw[:, 3].max() <= 255
    # No returns from the ego body: the closest ground return is beyond the roof shadow.
    assert np.hypot(raw[:, 0], raw[:, 1]).min() > 2.0


def test_every_sample_data_has_its_ego_pose_and_camera_chain(nusc: NuScenes) -> None:
    for rec in nusc.sample_data:
        pose = nusc.get("ego_pose", rec["ego_pose_token"])
        assert pose["timestamp"] == rec["timestamp"]
        assert (Path(nusc.dataroot) / rec["filename"]).is_file()
    for channel in ("CAM_FRONT", "CAM_BACK_LEFT"):
        sd = nusc.get("sample_data", nusc.sample[0]["data"][channel])
        while sd["prev"]:
            sd = nusc.get("sample_data", sd["prev"])
        stamps = [sd["timestamp"]]
        keys = int(sd["is_key_frame"])
        while sd["next"]:
            sd = nusc.get("sample_data", sd["next"])
            stamps.append(sd["timestamp"])
            keys += int(sd["is_key_frame"])
        assert keys == CFG.num_keyframes
        period = np.diff(stamps)
        assert np.all(np.abs(period - 83_333) <= 1), channel
        assert sd["width"] == 160 and sd["height"] == 90


def test_get_sample_data_camera_intrinsics_are_scaled(nusc: NuScenes) -> None:
    token = nusc.sample[4]["data"]["CAM_FRONT"]
    path, boxes, intrinsic = nusc.get_sample_data(token)
    assert Path(path).is_file()
    assert intrinsic.shape == (3, 3)
    np.testing.assert_allclose(intrinsic[0, 0], 1266.417203046554 * 0.1)
    img = cv2.imread(path)
    assert img.shape == (90, 160, 3)
    _, lidar_boxes, _ = nusc.get_sample_data(nusc.sample[4]["data"]["LIDAR_TOP"])
    assert len(lidar_boxes) == len(nusc.sample[4]["anns"]) > 0


def test_annotations_attributes_visibility_and_chains(nusc: NuScenes) -> None:
    attrs = {
        nusc.get("attribute", a)["name"]
        for r in nusc.sample_annotation
        for a in r["attribute_tokens"]
    }
    assert {"vehicle.moving", "vehicle.parked", "pedestrian.moving"} <= attrs
    assert {r["visibility_token"] for r in nusc.sample_annotation} <= {"1", "2", "3", "4"}
    assert max(r["num_lidar_pts"] for r in nusc.sample_annotation) > 50
    for inst in nusc.instance:
        ann = nusc.get("sample_annotation", inst["first_annotation_token"])
        n = 1
        while ann["next"]:
            nxt = nusc.get("sample_annotation", ann["next"])
            assert nxt["prev"] == ann["token"] and nxt["instance_token"] == inst["token"]
            ann = nxt
            n += 1
        assert n == inst["nbr_annotations"]
        assert ann["token"] == inst["last_annotation_token"]


def test_box_velocity_matches_truth(nusc: NuScenes, truth: dict[str, np.ndarray]) -> None:
    index = {tok: m for m, tok in enumerate(truth["object_instance_token"])}
    key_rows = np.nonzero(truth["sweep_is_keyframe"])[0]
    key_of_ts = {int(truth["sweep_timestamps_us"][r]): r for r in key_rows}
    errors = []
    for ann in nusc.sample_annotation:
        if not (ann["prev"] and ann["next"]) or not ann["category_name"].startswith("vehicle."):
            continue
        m = index[ann["instance_token"]]
        if truth["object_parked"][m]:
            continue
        row = key_of_ts[nusc.get("sample", ann["sample_token"])["timestamp"]]
        v_true = truth["object_velocity_mps"][row, m]
        window = truth["object_velocity_mps"][row - 10 : row + 11, m]
        # A centred 1 s difference equals the velocity where it changes linearly.
        if np.ptp(np.hypot(window[:, 0], window[:, 1])) > 1.0:
            continue
        v_dev = nusc.box_velocity(ann["token"])[:2]
        errors.append(np.hypot(*(v_dev - v_true)))
        np.testing.assert_allclose(
            ann["translation"][:2], truth["object_pose"][row, m, :2], atol=1e-9
        )
    assert len(errors) >= 3
    assert np.max(errors) < 0.5, errors


def test_render_sample_data_camera_and_lidar(nusc: NuScenes, tmp_path: Path) -> None:
    sample = nusc.sample[3]
    for channel in ("CAM_FRONT", "LIDAR_TOP"):
        out = tmp_path / f"{channel}.png"
        nusc.render_sample_data(sample["data"][channel], out_path=str(out), verbose=False)
        assert out.stat().st_size > 1000
    matplotlib.pyplot.close("all")


def test_box_centres_project_onto_their_rendered_boxes(
    nusc: NuScenes, world: tuple[Path, list[str]], truth: dict[str, np.ndarray]
) -> None:
    """LSS's lidar_check idea: the devkit's calibration puts each box where it was drawn."""
    out, names = world
    index = {tok: m for m, tok in enumerate(truth["object_instance_token"])}
    hits = total = 0
    for sample in nusc.sample:
        for channel, token in sample["data"].items():
            if not channel.startswith("CAM"):
                continue
            _, boxes, intrinsic = nusc.get_sample_data(token, box_vis_level=BoxVisibility.ALL)
            mask = cv2.imread(str(out / TRUTH_DIR / f"{names[0]}_masks" / f"{token}.png"), -1)
            image = cv2.imread(
                str(Path(nusc.dataroot) / nusc.get("sample_data", token)["filename"])
            )
            for box in boxes:
                if box.center[2] < 2.0 or box.center[2] > 40.0:
                    continue
                ann = nusc.get("sample_annotation", box.token)
                m = index[ann["instance_token"]]
                u, v = view_points(box.center[:, None], intrinsic, normalize=True)[:2, 0]
                col, row = int(u), int(v)
                if not (0 <= col < mask.shape[1] and 0 <= row < mask.shape[0]):
                    continue
                # The centre is on the box's silhouette: the box itself or whatever hides it,
                # never the sky.
                assert mask[row, col] != 0, (channel, box.name)
                if ann["visibility_token"] != "4":
                    continue
                total += 1
                hits += int(mask[row, col] == 2 + m)
                if mask[row, col] == 2 + m:
                    # The JPEG shows the object's colour there, not the sky's.
                    b, g, r = image[row, col].astype(int)
                    assert not (b > 200 and g > 180 and r > 160), (channel, box.name)
    assert total >= 5
    assert hits / total >= 0.85, (hits, total)


def test_truth_file_matches_tables(nusc: NuScenes, truth: dict[str, np.ndarray]) -> None:
    t = len(truth["sweep_timestamps_us"])
    m = len(truth["object_instance_token"])
    assert t == CFG.num_sweeps
    assert truth["sweep_timestamps_us"].dtype == np.int64
    assert truth["ego_pose"].shape == (t, 3) and truth["object_pose"].shape == (t, m, 3)
    assert truth["object_velocity_mps"].shape == (t, m, 2)
    assert truth["object_present"].shape == (t, m) and truth["object_present"].dtype == bool
    assert truth["object_size_wlh_m"].shape == (m, 3) and truth["object_z_m"].shape == (m,)
    assert truth["static_boxes"].shape[1] == 6 and len(truth["static_boxes"]) > 50
    parked = truth["object_parked"]
    assert parked.any() and not parked.all()
    np.testing.assert_array_equal(truth["object_velocity_mps"][:, parked], 0.0)
    cats = set(truth["object_category"])
    assert {"vehicle.car", "human.pedestrian.adult"} <= cats and len(cats) >= 4
    lidar = sorted(
        (r for r in nusc.sample_data if r["channel"] == "LIDAR_TOP"), key=lambda r: r["timestamp"]
    )
    np.testing.assert_array_equal([r["timestamp"] for r in lidar], truth["sweep_timestamps_us"])
    for i in (0, 37, t - 1):
        pose = nusc.get("ego_pose", lidar[i]["ego_pose_token"])
        x, y, z = pose["translation"]
        yaw = Quaternion(pose["rotation"]).yaw_pitch_roll[0]
        np.testing.assert_allclose([x, y], truth["ego_pose"][i, :2], atol=1e-9)
        assert abs(np.angle(np.exp(1j * (yaw - truth["ego_pose"][i, 2])))) < 1e-3
        np.testing.assert_allclose(z, ground_height_m(truth["ground_params"], x, y), atol=1e-9)
    speed = np.hypot(*truth["ego_velocity_mps"].T)
    assert speed.max() > 5.0 and speed.min() < 0.1  # the ego drives and stops
    yaws = np.concatenate([truth["ego_pose"][:, 2], truth["object_pose"][..., 2].ravel()])
    yaws = yaws[np.isfinite(yaws)]
    assert np.all((yaws > -np.pi - 1e-12) & (yaws <= np.pi + 1e-12))


def test_multisweep_and_interpolated_boxes(nusc: NuScenes, truth: dict[str, np.ndarray]) -> None:
    sample = nusc.sample[5]
    pc, times = LidarPointCloud.from_file_multisweep(
        nusc, sample, "LIDAR_TOP", "LIDAR_TOP", nsweeps=10
    )
    assert pc.nbr_points() > 250_000
    np.testing.assert_allclose(np.unique(times.round(3)), np.arange(10) * 0.05, atol=1e-3)
    # Between keyframes the devkit interpolates the boxes; for every object moving steadily
    # that is the truth at the sweep time.
    sd = nusc.get("sample_data", sample["data"]["LIDAR_TOP"])
    sweep = nusc.get("sample_data", nusc.get("sample_data", sd["prev"])["prev"])  # 0.1 s before
    row = int(np.searchsorted(truth["sweep_timestamps_us"], sweep["timestamp"]))
    assert truth["sweep_timestamps_us"][row] == sweep["timestamp"]
    index = {tok: m for m, tok in enumerate(truth["object_instance_token"])}
    checked = 0
    for box in nusc.get_boxes(sweep["token"]):
        m = index[nusc.get("sample_annotation", box.token)["instance_token"]]
        v = truth["object_velocity_mps"][row - 10 : row + 1, m]
        if np.ptp(v[:, 0]) > 0.2 or np.ptp(v[:, 1]) > 0.2:
            continue
        np.testing.assert_allclose(box.center[:2], truth["object_pose"][row, m, :2], atol=0.05)
        checked += 1
    assert checked >= 10


def test_points_are_motion_compensated(nusc: NuScenes, truth: dict[str, np.ndarray]) -> None:
    """High returns (z > 4 m: buildings and poles only) lie on the static boxes in the world
    frame for a sweep taken at speed: the sensor moved ~0.4 m during that revolution."""
    speed = np.hypot(*truth["ego_velocity_mps"].T)
    row = int(np.argmax(speed))
    assert speed[row] > 5.0
    ts = int(truth["sweep_timestamps_us"][row])
    sd = next(r for r in nusc.sample_data if r["channel"] == "LIDAR_TOP" and r["timestamp"] == ts)
    pc = LidarPointCloud.from_file(str(Path(nusc.dataroot) / sd["filename"]))
    cs = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
    pose = nusc.get("ego_pose", sd["ego_pose_token"])
    pc.rotate(Quaternion(cs["rotation"]).rotation_matrix)
    pc.translate(np.array(cs["translation"]))
    pc.rotate(Quaternion(pose["rotation"]).rotation_matrix)
    pc.translate(np.array(pose["translation"]))
    xyz = pc.points[:3].T
    ground = ground_height_m(truth["ground_params"], xyz[:, 0], xyz[:, 1])
    high = xyz[
        (xyz[:, 2] - ground > 4.0) & (np.hypot(*(xyz[:, :2] - pose["translation"][:2]).T) < 40)
    ]
    assert len(high) > 500
    boxes = truth["static_boxes"]
    rel = high[:, None, :2] - boxes[None, :, :2]
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    local = np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], -1)
    dz = high[:, None, 2] - truth["static_z_m"][None, :]
    excess = np.maximum.reduce(
        [
            np.abs(local[..., 0]) - 0.5 * boxes[:, 3],
            np.abs(local[..., 1]) - 0.5 * boxes[:, 4],
            np.abs(dz) - 0.5 * boxes[:, 5],
        ]
    )
    distance = np.min(np.abs(excess), axis=1)  # to the nearest box surface, metres
    assert np.quantile(distance, 0.95) < 0.06, np.quantile(distance, [0.5, 0.95, 1.0])
