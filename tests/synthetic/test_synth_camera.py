"""The camera renderer: kernel/numpy parity of its geometry and the depth order."""

from __future__ import annotations

import numpy as np
import pytest

from dogm_pipeline.synthetic import rig
from dogm_pipeline.synthetic.camera import (
    PIXEL_GROUND,
    PIXEL_SKY,
    render_image,
    render_instance_numpy,
)
from dogm_pipeline.synthetic.ground import (
    ground_height_m,
    make_ground_params,
    world_from_ego_on_ground,
)

SIZE = (160, 90)


def _camera(ground: np.ndarray, channel: str = "CAM_FRONT") -> tuple[np.ndarray, np.ndarray]:
    cam = next(c for c in rig.CAMERAS if c.channel == channel)
    ego = world_from_ego_on_ground(ground, np.array([[200.0, 200.0, 0.3]]))[0]
    return cam.intrinsic_scaled(0.1), ego @ cam.ego_from_sensor()


def _render(boxes: np.ndarray, ground: np.ndarray, channel: str = "CAM_FRONT"):
    intrinsic, pose = _camera(ground, channel)
    rgb, instance = render_image(
        intrinsic=intrinsic,
        world_from_cam=pose,
        image_size_px=SIZE,
        boxes=boxes,
        box_rgb=np.full((len(boxes), 3), 200.0),
        box_material=np.full(len(boxes), -1, dtype=np.int64),
        ground_params=ground,
        street_coords_m=np.array([70.0, 140.0, 210.0, 280.0, 350.0]),
    )
    return rgb, instance, intrinsic, pose


@pytest.mark.parametrize(("seed", "channel"), [(0, "CAM_FRONT"), (1, "CAM_BACK_LEFT")])
def test_render_kernel_geometry_matches_numpy_twin(seed: int, channel: str) -> None:
    rng = np.random.default_rng(seed)
    ground = make_ground_params(rng)
    n = 40
    boxes = np.zeros((n, 7))
    boxes[:, 0:2] = 200.0 + rng.uniform(-40.0, 40.0, size=(n, 2))
    boxes[:, 3] = rng.uniform(-np.pi, np.pi, size=n)
    boxes[:, 4:7] = rng.uniform(0.5, 8.0, size=(n, 3))
    boxes[:, 2] = ground_height_m(ground, boxes[:, 0], boxes[:, 1]) + 0.5 * boxes[:, 6]
    keep = np.hypot(boxes[:, 0] - 200.0, boxes[:, 1] - 200.0) > 6.0
    boxes = boxes[keep]
    _, instance, intrinsic, pose = _render(boxes, ground, channel)
    twin, _ = render_instance_numpy(
        intrinsic=intrinsic,
        world_from_cam=pose,
        image_size_px=SIZE,
        boxes=boxes,
        ground_params=ground,
    )
    agree = np.mean(instance == twin)
    assert agree > 0.995, agree
    assert (twin >= 0).mean() > 0.05 and (twin == PIXEL_SKY).any()


def test_nearer_box_hides_farther_box_in_either_order() -> None:
    ground = np.zeros((1, 4))
    # Camera at (200, 200) facing yaw 0.3: put a small box in front of a big one.
    heading = np.array([np.cos(0.3), np.sin(0.3)])
    near = [*(np.array([200.0, 200.0]) + 10.0 * heading), 1.0, 0.3, 2.0, 2.0, 2.0]
    far = [*(np.array([200.0, 200.0]) + 25.0 * heading), 3.0, 0.3, 4.0, 12.0, 6.0]
    for order in ([near, far], [far, near]):
        boxes = np.array(order)
        _, instance, intrinsic, pose = _render(boxes, ground)
        near_idx = order.index(near)
        centre = np.linalg.inv(pose) @ np.array([*near[:3], 1.0])
        u, v, w = intrinsic @ centre[:3]
        assert instance[int(v / w), int(u / w)] == near_idx
        assert np.count_nonzero(instance == 1 - near_idx) > 0  # the far box shows around it
    assert (instance == PIXEL_GROUND).any()
