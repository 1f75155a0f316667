"""The colour code on hand-made inputs: each DOGM state has its paper colour, the motion
wheel colours a cell moving forward (+x, up the image) as its legend says, and ``dogm
filter``'s PNGs use the same code."""

from __future__ import annotations

import numpy as np
import pytest

from data_schemas import v1
from dogm_pipeline.filter.export import states_image, velocity_image
from dogm_pipeline.filter.frames import STATE_NAMES, DogmFrame
from dogm_pipeline.geometry import FlatPose, GridSpec, local_vectors_to_grid_channels
from dogm_pipeline.render.colors import (
    dogm_rgb,
    instance_rgb,
    motion_rgb,
    time_colors,
    time_composite,
    wheel_legend,
)
from dogm_pipeline.render.panels import flow_motion_image


def _one(value: float) -> np.ndarray:
    return np.full((1, 1), value)


@pytest.mark.parametrize(
    ("unknown", "dynamic", "static", "rgb"),
    [
        (1.0, 0.0, 0.0, (1.0, 0.0, 0.0)),  # unknown: red
        (0.0, 1.0, 0.0, (0.0, 1.0, 0.0)),  # dynamic: green
        (0.0, 0.0, 1.0, (0.0, 0.0, 1.0)),  # static: blue
        (0.0, 0.0, 0.0, (0.0, 0.0, 0.0)),  # free: black
        (0.5, 0.25, 0.0, (0.5, 0.25, 0.0)),  # mixed: each channel its probability
    ],
)
def test_each_dogm_state_has_the_papers_colour(
    unknown: float, dynamic: float, static: float, rgb: tuple[float, float, float]
) -> None:
    got = dogm_rgb(_one(unknown), _one(dynamic), _one(static))[0, 0]
    np.testing.assert_allclose(got, rgb)


def _motion_of_local(vx: float, vy: float) -> np.ndarray:
    """Colour of a cell moving with local (x forward, y left) velocity, via the grid axes."""
    col, row = local_vectors_to_grid_channels(np.array([vx, vy]))
    return motion_rgb(_one(col), _one(row), full_scale=1.0)[0, 0]


def _legend_pixel(where: str) -> np.ndarray:
    """The legend's colour at the rim of the wheel, in the direction ``where`` on screen."""
    legend = wheel_legend(51)
    centre, rim = 25, 0
    r, c = {
        "up": (rim, centre),
        "down": (50 - rim, centre),
        "left": (centre, rim),
        "right": (centre, 50 - rim),
    }[where]
    assert legend[r, c, 3] == 1.0  # inside the disk
    return legend[r, c, :3]


@pytest.mark.parametrize(
    ("vx", "vy", "screen"),
    [(1.0, 0.0, "up"), (-1.0, 0.0, "down"), (0.0, 1.0, "left"), (0.0, -1.0, "right")],
)
def test_the_wheel_colours_motion_as_its_legend_says(vx: float, vy: float, screen: str) -> None:
    # +x is forward, drawn up the image; +y is the ego's left (CONVENTIONS.md §2)
    np.testing.assert_allclose(_motion_of_local(vx, vy), _legend_pixel(screen), atol=1e-9)


def test_the_wheel_directions_are_distinct_colours() -> None:
    colours = [_legend_pixel(w) for w in ("up", "down", "left", "right")]
    for i in range(4):
        for j in range(i + 1, 4):
            assert np.abs(colours[i] - colours[j]).max() > 0.5
    # right is red, forward (up) yellow-green: matplotlib's HSV wheel, counter-clockwise
    np.testing.assert_allclose(_legend_pixel("right"), (1.0, 0.0, 0.0), atol=0.05)
    up = _legend_pixel("up")
    assert up[1] > 0.95 and up[0] > 0.4 and up[2] < 0.05


def test_at_rest_is_white_and_weight_zero_is_black() -> None:
    np.testing.assert_allclose(motion_rgb(_one(0.0), _one(0.0), full_scale=5.0)[0, 0], 1.0)
    np.testing.assert_allclose(
        motion_rgb(_one(3.0), _one(-2.0), full_scale=5.0, weight=0.0)[0, 0], 0.0
    )
    half = motion_rgb(_one(2.5), _one(0.0), full_scale=5.0)[0, 0]
    np.testing.assert_allclose(half, (1.0, 0.5, 0.5))  # half the full scale: half saturated


def test_time_composite_puts_the_later_step_on_top() -> None:
    colors = time_colors(3)
    assert np.all(colors[0] < 0.05)  # the present is black (the paper's Fig. 3)
    grids = np.zeros((3, 1, 3))
    grids[0, 0, :2] = 1.0  # step 0 covers cells 0 and 1
    grids[2, 0, 1:] = 1.0  # step 2 covers cells 1 and 2
    out = time_composite(grids, colors)
    np.testing.assert_allclose(out[0, 0], colors[0])
    np.testing.assert_allclose(out[0, 1], colors[2])  # the later step wins
    np.testing.assert_allclose(out[0, 2], colors[2])
    grids[:] = 0.0
    np.testing.assert_allclose(time_composite(grids, colors), 1.0)  # white background


def test_instance_zero_is_black_and_ids_differ() -> None:
    rgb = instance_rgb(np.array([[0, 1, 2]]))
    np.testing.assert_allclose(rgb[0, 0], 0.0)
    assert np.abs(rgb[0, 1] - rgb[0, 2]).max() > 0.1


def test_dogm_filter_pictures_use_the_same_code() -> None:
    size = 4
    states = np.zeros((4, size, size), np.float32)
    states[STATE_NAMES.index("free"), 0] = 1.0
    states[STATE_NAMES.index("static"), 1] = 1.0
    states[STATE_NAMES.index("dynamic"), 2] = 1.0
    states[STATE_NAMES.index("unknown"), 3] = 1.0
    velocity = np.zeros((2, size, size), np.float32)
    velocity[1, 2] = -10.0  # the dynamic row moves up the image: forward on a yaw-0 grid
    frame = DogmFrame(
        timestamp_us=0,
        sample_token="s",
        grid=GridSpec(size_cells=size, resolution_m=0.5),
        grid_pose=FlatPose(x_m=0.0, y_m=0.0, yaw_rad=0.0),
        states=states,
        velocity=velocity,
        velocity_cov=np.zeros((3, size, size), np.float32),
        velocity_valid=np.ones((size, size), bool),
    )
    img = states_image(frame)
    assert img.dtype == np.uint8
    # one state per grid row
    np.testing.assert_array_equal(img[0], 0)  # free black
    np.testing.assert_array_equal(img[1, 0], (0, 0, 255))  # static blue
    np.testing.assert_array_equal(img[2, 0], (0, 255, 0))  # dynamic green
    np.testing.assert_array_equal(img[3, 0], (255, 0, 0))  # unknown red
    vel = velocity_image(frame, full_speed_mps=10.0)
    np.testing.assert_array_equal(vel[0], 0)  # free: black
    np.testing.assert_array_equal(vel[1, 0], (255, 255, 255))  # static at rest: white
    expected = np.round(_legend_pixel("up") * 255.0)
    np.testing.assert_allclose(vel[2, 0], expected, atol=1)  # forward: the legend's "up"


def test_a_backward_flow_is_drawn_as_the_motion_it_implies() -> None:
    # a car that drove forward (up the image, rows decreasing) by d cells has the backward
    # flow position(t+k-1) - position(t+k) = +d rows on its cells: drawn as forward
    d = 40.0  # cells per 0.5 s step: 20 m/s, past the wheel's full scale
    flow = np.array([[[0.0]], [[d]]])
    forward = flow_motion_image(flow, np.ones((1, 1)), v1.GRID_RESOLUTION_M)[0, 0]
    np.testing.assert_allclose(forward, _legend_pixel("up"), atol=1e-9)
    left = flow_motion_image(np.array([[[d]], [[0.0]]]), np.ones((1, 1)), v1.GRID_RESOLUTION_M)
    np.testing.assert_allclose(left[0, 0], _legend_pixel("left"), atol=1e-9)
