"""Geometry: a frustum point at a known depth projects back to its pixel with the devkit's
calibration, with and without augmentation; the warped image agrees with the matrix."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from nuscenes.utils.geometry_utils import view_points

from dogm_pipeline.semantics.camera.augment import eval_transform, sample_transform
from dogm_pipeline.semantics.camera.geometry import ego_points, flat_ego_from_camera, frustum
from dogm_pipeline.semantics.camera.presets import camera_preset
from dogm_pipeline.sensors import NuScenesReader
from dogm_pipeline.synthetic import VERSION as SYNTH_VERSION
from tests.fixtures.worlds import synthetic_world

LIFT = camera_preset("tiny").model.lift
AUG = camera_preset("tiny").augment


@pytest.fixture(scope="module")
def keyframe_and_cameras(tmp_path_factory: pytest.TempPathFactory):
    world = synthetic_world("one-scene-6s", tmp_path_factory)
    reader = NuScenesReader(world.dataroot, SYNTH_VERSION)
    scene = reader.scene(world.scene_names[0], lidar_rate="keyframes")
    keyframe = scene.keyframes[3]
    return keyframe, reader.cameras(keyframe.sample_token)


@pytest.mark.parametrize("augmented", [False, True])
def test_frustum_point_projects_back_to_its_pixel(keyframe_and_cameras, augmented) -> None:
    keyframe, cams = keyframe_and_cameras
    rng = np.random.default_rng(4)
    fr = frustum(LIFT)
    for cam in cams:
        size = (cam.width_px, cam.height_px)
        t = sample_transform(size, LIFT, AUG, rng) if augmented else eval_transform(size, LIFT, AUG)
        post = t.input_from_image()
        ego = flat_ego_from_camera(cam, keyframe)
        pts = ego_points(
            fr,
            torch.tensor(post)[None, None],
            torch.tensor(cam.intrinsics)[None, None],
            torch.tensor(ego)[None, None],
        )[0, 0].double()
        # the devkit's projection: ego point -> camera frame -> pixels of the original image
        d, i, j = 17, 5, 9
        p_ego = pts[d, i, j].numpy()
        p_cam = np.linalg.inv(ego) @ np.append(p_ego, 1.0)
        assert p_cam[2] == pytest.approx(float(fr[d, i, j, 2]), abs=1e-3)  # depth along z
        uv = view_points(p_cam[:3, None], cam.intrinsics, normalize=True)[:2, 0]
        want = np.linalg.inv(post) @ np.array([float(fr[d, i, j, 0]), float(fr[d, i, j, 1]), 1.0])
        np.testing.assert_allclose(uv, want[:2], atol=1e-2)


def test_the_warped_image_agrees_with_the_matrix() -> None:
    size = (400, 225)
    rng = np.random.default_rng(0)
    for t in [eval_transform(size, LIFT, AUG)] + [
        sample_transform(size, LIFT, AUG, rng) for _ in range(4)
    ]:
        image = np.zeros((size[1], size[0], 3), np.uint8)
        u, v = 230.5, 150.5  # a 5 x 5 px dot centred here (continuous coordinates)
        image[148:153, 228:233] = 255
        out = t.apply(image).astype(np.float64)[..., 0]
        want = t.input_from_image() @ np.array([u, v, 1.0])
        if not (0 <= want[0] < LIFT.image_width_px and 0 <= want[1] < LIFT.image_height_px):
            continue
        vv, uu = np.nonzero(out > 0)
        w = out[vv, uu]
        centroid = np.array([(uu + 0.5) @ w / w.sum(), (vv + 0.5) @ w / w.sum()])
        np.testing.assert_allclose(centroid, want[:2], atol=0.6)
