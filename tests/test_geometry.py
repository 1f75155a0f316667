"""Flat poses, the grid layout and vector channels of CONVENTIONS.md §2."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from dogm_pipeline.geometry import (
    OUTPUT_GRID,
    FlatPose,
    GridSpec,
    grid_channels_to_world_vectors,
    transform_points_2d,
    world_vectors_to_grid_channels,
)
from dogm_pipeline.sensors import transform_matrix

coords = st.floats(-1e3, 1e3, allow_nan=False)
yaws = st.floats(-math.pi, math.pi, allow_nan=False)


def test_output_grid_cell_centres() -> None:
    centres = OUTPUT_GRID.cell_centers_local()
    assert centres.shape == (240, 240, 2)
    # cell (0, 0): front-left corner; x = 30 - 0.125, y = 30 - 0.125
    np.testing.assert_allclose(centres[0, 0], [29.875, 29.875])
    # row grows backward (-x), col grows to the right (-y)
    np.testing.assert_allclose(centres[10, 0, 0], 30 - 10.5 * 0.25)
    np.testing.assert_allclose(centres[0, 10, 1], 30 - 10.5 * 0.25)
    np.testing.assert_allclose(centres[239, 239], [-29.875, -29.875])


@given(x=coords, y=coords, yaw=yaws)
def test_pose_from_nuscenes_transform(x: float, y: float, yaw: float) -> None:
    q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    pose = FlatPose.from_matrix(transform_matrix([x, y, 1.5], q))
    assert math.isclose(pose.x_m, x, abs_tol=1e-9) and math.isclose(pose.y_m, y, abs_tol=1e-9)
    assert math.isclose(math.remainder(pose.yaw_rad - yaw, 2 * math.pi), 0.0, abs_tol=1e-9)


@given(a=st.tuples(coords, coords, yaws), b=st.tuples(coords, coords, yaws))
def test_relative_pose_is_absolute(a, b) -> None:
    pa = FlatPose(x_m=a[0], y_m=a[1], yaw_rad=a[2])
    pb = FlatPose(x_m=b[0], y_m=b[1], yaw_rad=b[2])
    rel = pb.relative_to(pa)  # a_from_b
    np.testing.assert_allclose(pa.compose(rel).matrix(), pb.matrix(), atol=1e-8)


@given(rc=st.tuples(st.floats(0, 240), st.floats(0, 240)))
def test_pixel_local_round_trip(rc) -> None:
    grid = GridSpec(size_cells=240, resolution_m=0.25)
    back = grid.local_to_pixel(grid.pixel_to_local(np.array(rc)))
    np.testing.assert_allclose(back, rc, atol=1e-9)


def test_vector_channels() -> None:
    # ego facing +x in the world (yaw 0): forward motion moves up the image (-rows)
    np.testing.assert_allclose(world_vectors_to_grid_channels(np.array([1.0, 0.0]), 0.0), [0, -1])
    # leftward motion moves left in the image (-cols)
    np.testing.assert_allclose(world_vectors_to_grid_channels(np.array([0.0, 1.0]), 0.0), [-1, 0])
    # a grid turned by +90 deg: world +y is its forward
    np.testing.assert_allclose(
        world_vectors_to_grid_channels(np.array([0.0, 1.0]), math.pi / 2), [0, -1], atol=1e-12
    )


@given(v=st.tuples(coords, coords), yaw=yaws)
def test_vector_channels_round_trip(v, yaw) -> None:
    ch = world_vectors_to_grid_channels(np.array(v), yaw)
    np.testing.assert_allclose(grid_channels_to_world_vectors(ch, yaw), v, atol=1e-7)


def test_points_move_consistently_with_vectors() -> None:
    """A point moved by a world vector lands where the grid-channel vector says."""
    grid = OUTPUT_GRID
    pose = FlatPose(x_m=5.0, y_m=-3.0, yaw_rad=0.7)
    grid_from_world = np.linalg.inv(pose.matrix())
    p0 = np.array([6.0, -2.0])
    dv = np.array([1.2, -0.4])
    px0 = grid.local_to_pixel(transform_points_2d(grid_from_world, p0))
    px1 = grid.local_to_pixel(transform_points_2d(grid_from_world, p0 + dv))
    ch = world_vectors_to_grid_channels(dv, pose.yaw_rad) / grid.resolution_m
    np.testing.assert_allclose(px1 - px0, [ch[1], ch[0]], atol=1e-9)  # (row, col) vs (col, row)
