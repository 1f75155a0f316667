"""Allo-centric transform: numba/numpy parity, static objects stay put, vectors rotate."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dogm_pipeline.allocentric import (
    AllocentricConfig,
    input_frame,
    resample_dogm,
    window_inputs,
)
from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose, GridSpec
from tests.fixtures.toy import toy_dogm_frame, toy_scene, turning_ego

FILTER_GRID = GridSpec(size_cells=800, resolution_m=0.1)  # 80 m at 0.1 m


@pytest.fixture(scope="module")
def random_dogm() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    g = GridSpec(size_cells=90, resolution_m=0.1)
    raw = rng.random((4, *g.shape)).astype(np.float32)
    states = (raw / raw.sum(0, keepdims=True)).astype(np.float32)
    vel = rng.normal(0, 3, (2, *g.shape)).astype(np.float32)
    return states, vel


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(-2, 2),
    y=st.floats(-2, 2),
    yaw=st.floats(-math.pi, math.pi),
    yaw_s=st.floats(-1, 1),
    samples=st.integers(1, 4),
)
def test_numba_kernel_matches_numpy_twin(
    random_dogm, x: float, y: float, yaw: float, yaw_s: float, samples: int
) -> None:
    states, vel = random_dogm
    src = GridSpec(size_cells=90, resolution_m=0.1)
    tgt = GridSpec(size_cells=30, resolution_m=0.25)
    ps, pt = FlatPose(x_m=0.3, y_m=-0.2, yaw_rad=yaw_s), FlatPose(x_m=x, y_m=y, yaw_rad=yaw)
    a = resample_dogm(states, vel, src, ps, tgt, pt, samples_per_side=samples, use_numba=True)
    b = resample_dogm(states, vel, src, ps, tgt, pt, samples_per_side=samples, use_numba=False)
    np.testing.assert_allclose(a[0], b[0], atol=1e-5)
    np.testing.assert_allclose(a[1], b[1], atol=1e-4)
    # probabilities still sum to 1 (cells outside the source count as unknown)
    np.testing.assert_allclose(a[0].sum(0), 1.0, atol=1e-5)


def test_cells_outside_the_filter_grid_are_unknown() -> None:
    small = GridSpec(size_cells=200, resolution_m=0.1)  # 20 m: most of the 60 m crop is outside
    states = np.zeros((4, *small.shape), np.float32)
    states[0] = 1.0
    out, vel = resample_dogm(
        states,
        np.zeros((2, *small.shape), np.float32),
        small,
        FlatPose(x_m=0, y_m=0, yaw_rad=0),
        OUTPUT_GRID,
        FlatPose(x_m=0, y_m=0, yaw_rad=0),
    )
    assert out[3, 0, 0] == 1.0 and out[0, 0, 0] == 0.0
    assert out[0, 120, 120] == 1.0
    assert not vel.any()


def test_area_average_of_a_checkerboard() -> None:
    src = GridSpec(size_cells=900, resolution_m=0.1)
    states = np.zeros((4, *src.shape), np.float32)
    rr, cc = np.indices(src.shape)
    states[1] = ((rr + cc) % 2).astype(np.float32)
    states[0] = 1.0 - states[1]
    out, _ = resample_dogm(
        states,
        np.zeros((2, *src.shape), np.float32),
        src,
        FlatPose(x_m=0, y_m=0, yaw_rad=0),
        OUTPUT_GRID,
        FlatPose(x_m=0.0, y_m=0.0, yaw_rad=0.3),
        samples_per_side=5,
    )
    assert abs(out[1].mean() - 0.5) < 0.01
    assert out[1].std() < 0.15  # averaged, not aliased to 0/1


def test_velocities_are_occupancy_weighted() -> None:
    src = GridSpec(size_cells=600, resolution_m=0.1)
    states = np.zeros((4, *src.shape), np.float32)
    states[0] = 1.0
    vel = np.zeros((2, *src.shape), np.float32)
    vel[0] = 7.0  # free cells carry a junk velocity: it must not leak in
    states[:, 300:303, 300:303] = 0.0
    states[2, 300:303, 300:303] = 1.0
    vel[0, 300:303, 300:303] = 2.0
    out, v = resample_dogm(
        states,
        vel,
        src,
        FlatPose(x_m=0, y_m=0, yaw_rad=0),
        OUTPUT_GRID,
        FlatPose(x_m=0, y_m=0, yaw_rad=0),
    )
    occupied = out[2] > 0
    np.testing.assert_allclose(v[0][occupied], 2.0, atol=1e-5)
    assert not v[:, ~occupied].any()


@pytest.mark.parametrize("ego_yaw", [0.0, math.pi / 2, -2.3])
def test_velocity_vectors_rotate_with_the_frame(ego_yaw: float) -> None:
    kf = toy_scene("s", [FlatPose(x_m=3.0, y_m=4.0, yaw_rad=ego_yaw)], [[]]).keyframes[0]
    frame = toy_dogm_frame(
        kf,
        FILTER_GRID,
        occupied_world_m=[(8.0, 4.0, 2.0)],
        velocity_world_mps=(5.0, 1.0),
        dynamic=True,
    )
    inputs = input_frame(
        frame,
        FlatPose.from_matrix(kf.lidar.world_from_ego),
        np.zeros(OUTPUT_GRID.shape, np.float32),
        AllocentricConfig(),
    )
    occ = inputs[1] > 0.99
    assert occ.sum() > 100
    # world (5, 1) in the ego frame, then channels (col, row) = (-vy_local, -vx_local)
    c, s = math.cos(-ego_yaw), math.sin(-ego_yaw)
    vx, vy = c * 5.0 - s * 1.0, s * 5.0 + c * 1.0
    np.testing.assert_allclose(inputs[3][occ], -vy, atol=1e-4)
    np.testing.assert_allclose(inputs[4][occ], -vx, atol=1e-4)


def test_static_world_object_stays_on_its_cell_while_the_ego_drives_and_turns() -> None:
    poses = turning_ego(7, speed_mps=9.0, yaw_rate_rps=0.35)
    scene = toy_scene("s", poses, [[]] * 7)
    landmark = (poses[2].x_m + 6.0, poses[2].y_m - 4.0, 0.6)
    frames = [
        toy_dogm_frame(kf, FILTER_GRID, occupied_world_m=[landmark]) for kf in scene.keyframes
    ]
    target = FlatPose.from_matrix(scene.keyframes[2].lidar.world_from_ego)
    zeros = np.zeros(OUTPUT_GRID.shape, np.float32)
    centroids = []
    for f in frames:  # every keyframe of the window moved into the frame of t
        static = input_frame(f, target, zeros, AllocentricConfig())[2]
        rr, cc = np.indices(static.shape)
        centroids.append([(static * rr).sum() / static.sum(), (static * cc).sum() / static.sum()])
    centroids = np.array(centroids)
    assert np.abs(centroids - centroids[2]).max() <= 1.0
    # and it sits where the geometry puts it
    local = np.linalg.inv(target.matrix()) @ np.array([landmark[0], landmark[1], 1.0])
    expected = OUTPUT_GRID.local_to_pixel(local[:2]) - 0.5
    np.testing.assert_allclose(centroids[2], expected, atol=0.5)
    inputs = window_inputs(frames[:3], target, [zeros] * 3, AllocentricConfig())
    assert inputs.shape == (3, 6, 240, 240) and inputs.dtype == np.float32


def test_probability_resample_numba_equals_numpy_and_moves_a_blob() -> None:
    from dogm_pipeline.allocentric import resample_probability
    from dogm_pipeline.geometry import FlatPose, GridSpec

    source = GridSpec(size_cells=40, resolution_m=1.0)
    target = GridSpec(size_cells=48, resolution_m=0.5)
    values = np.zeros(source.shape, np.float32)
    values[10, 25] = 1.0  # x = 20 - 10.5 = 9.5 m, y = 20 - 25.5 = -5.5 m in the source frame
    src, tgt = FlatPose(x_m=3.0, y_m=1.0, yaw_rad=0.3), FlatPose(x_m=5.0, y_m=2.0, yaw_rad=0.5)
    a = resample_probability(values, source, src, target, tgt, samples_per_side=3)
    b = resample_probability(values, source, src, target, tgt, samples_per_side=3, use_numba=False)
    np.testing.assert_allclose(a, b, atol=1e-6)
    # the blob's mass (1 m^2) is where the poses put it, in 0.25 m^2 cells
    assert a.sum() * 0.25 == pytest.approx(1.0, abs=0.15)
    rr, cc = np.nonzero(a)
    local = target.pixel_to_local(np.stack([rr + 0.5, cc + 0.5], axis=-1))
    world = (tgt.matrix() @ np.c_[local, np.ones(len(local))].T).T[:, :2]
    want = (src.matrix() @ np.array([9.5, -5.5, 1.0]))[:2]
    np.testing.assert_allclose((world * a[rr, cc, None]).sum(0) / a[rr, cc].sum(), want, atol=0.3)
