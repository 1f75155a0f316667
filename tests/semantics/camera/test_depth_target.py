"""The lift's LiDAR depth-bin targets: a point at a frustum point's place gets that point's
bin in that feature pixel, with and without augmentation; the keyframe's own LiDAR gives
targets in every camera, nearer in the lower rows."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dogm_pipeline.semantics.camera.augment import eval_transform, sample_transform
from dogm_pipeline.semantics.camera.data import CameraKeyframes, collate_keyframes
from dogm_pipeline.semantics.camera.depth_target import (
    NO_DEPTH,
    depth_bin_target,
    lidar_world_points,
)
from dogm_pipeline.semantics.camera.geometry import (
    ego_points,
    flat_ego_from_camera,
    flat_ego_from_world,
    frustum,
)
from dogm_pipeline.semantics.camera.presets import camera_preset
from dogm_pipeline.semantics.camera.training import depth_cross_entropy
from dogm_pipeline.sensors import NuScenesReader
from dogm_pipeline.sensors.points import load_lidar_points
from dogm_pipeline.synthetic import VERSION as SYNTH_VERSION
from tests.fixtures.worlds import synthetic_world

RUN = camera_preset("tiny")
LIFT = RUN.model.lift


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory):
    return synthetic_world("one-scene-6s", tmp_path_factory)


@pytest.fixture(scope="module")
def keyframe_and_cameras(world):
    reader = NuScenesReader(world.dataroot, SYNTH_VERSION)
    keyframe = reader.scene(world.scene_names[0], lidar_rate="keyframes").keyframes[3]
    return keyframe, reader.cameras(keyframe.sample_token)


@pytest.mark.parametrize("augmented", [False, True])
def test_a_point_on_the_frustum_gets_its_bin(keyframe_and_cameras, augmented) -> None:
    keyframe, cams = keyframe_and_cameras
    rng = np.random.default_rng(7)
    fr = frustum(LIFT)
    world_from_flat = np.linalg.inv(flat_ego_from_world(keyframe))
    for cam in cams:
        size = (cam.width_px, cam.height_px)
        t = sample_transform(size, LIFT, RUN.augment, rng) if augmented else None
        t = t or eval_transform(size, LIFT, RUN.augment)
        post = t.input_from_image()
        pts = ego_points(
            fr,
            torch.tensor(post)[None, None],
            torch.tensor(cam.intrinsics)[None, None],
            torch.tensor(flat_ego_from_camera(cam, keyframe))[None, None],
        )[0, 0].double()
        for d, i, j in [(3, 2, 4), (20, 5, 11), (40, 7, 20)]:
            p = world_from_flat @ np.append(pts[d, i, j].numpy(), 1.0)
            target = depth_bin_target(p[None, :3], cam, post, LIFT)
            assert target[i, j] == d
            assert (target == NO_DEPTH).sum() == target.size - 1


def test_the_keyframe_lidar_gives_targets_nearer_below(keyframe_and_cameras) -> None:
    keyframe, cams = keyframe_and_cameras
    points = lidar_world_points(keyframe, load_lidar_points(keyframe.lidar))
    for cam in cams:
        post = eval_transform((cam.width_px, cam.height_px), LIFT, RUN.augment).input_from_image()
        target = depth_bin_target(points, cam, post, LIFT)
        assert target.shape == LIFT.feature_shape
        assert (target != NO_DEPTH).mean() > 0.2, cam.channel
        bottom = target[-1][target[-1] != NO_DEPTH]
        assert len(bottom) and bottom.max() < LIFT.depth_bins // 2, cam.channel


def test_the_dataset_makes_depth_targets_only_when_asked(world) -> None:
    reader = NuScenesReader(world.dataroot, SYNTH_VERSION)
    plain = CameraKeyframes(reader, RUN, max_keyframes=2)
    with_depth = CameraKeyframes(reader, RUN, max_keyframes=2, augment=True, depth_targets=True)
    batch = collate_keyframes([with_depth[0], with_depth[1]])
    assert batch.depth.shape == (2, RUN.augment.cameras_kept, *LIFT.feature_shape)
    assert (batch.depth != NO_DEPTH).any()
    assert (torch.from_numpy(plain[0]["depth"]) == NO_DEPTH).all()
    # the cross entropy is finite where targets exist, zero (with a graph) where none do
    probs = torch.full((2, batch.depth.shape[1], LIFT.depth_bins, *LIFT.feature_shape), 1.0)
    probs = (probs / LIFT.depth_bins).requires_grad_()
    ce = depth_cross_entropy(probs, batch.depth)
    assert float(ce.detach()) == pytest.approx(np.log(LIFT.depth_bins), rel=1e-4)
    none = depth_cross_entropy(probs, torch.full_like(batch.depth, NO_DEPTH))
    none.backward()
    assert float(none.detach()) == 0.0
