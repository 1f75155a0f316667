"""The HDL-32E ray caster: kernel/numpy parity and known geometric setups."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dogm_pipeline.synthetic import lidar, raycast, rig
from dogm_pipeline.synthetic.ground import (
    ground_height_m,
    make_ground_params,
    ray_ground_distance,
    ray_ground_distance_numpy,
)

FLAT = np.zeros((1, 4))


def _sensor_steps(x: float = 0.0, y: float = 0.0, z: float = 1.84) -> np.ndarray:
    """(A, 4, 4) world_from_lidar of a static sensor looking along world +x (nuScenes yaw)."""
    t = np.eye(4)
    # LiDAR frame x right, y forward: world_from_lidar is a -90 deg yaw.
    t[:3, :3] = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t[:3, 3] = (x, y, z)
    return np.repeat(t[None], rig.AZIMUTH_STEPS, axis=0)


def _cast(boxes: np.ndarray, noise_m: float = 0.0, ground: np.ndarray = FLAT):
    steps = _sensor_steps()
    ref = np.linalg.inv(steps[-1])
    return lidar.cast_sweep(
        world_from_lidar_steps=steps,
        lidar_from_world_ref=ref,
        step_dt_s=rig.firing_time_offset_us() / 1e6,
        boxes=boxes,
        box_intensity=np.full(len(boxes), 80.0),
        ground_params=ground,
        rng=np.random.default_rng(0),
        range_noise_m=noise_m,
        dropout=0.0,
    )


def _box(x: float, y: float, length: float, width: float, height: float, yaw: float = 0.0):
    return [x, y, 0.5 * height, yaw, length, width, height, 0.0, 0.0, 0.0]


def test_box_face_returns_at_expected_range() -> None:
    # A 4 m long box whose near face is 10 m ahead of the sensor.
    boxes = np.array([_box(12.0, 0.0, 4.0, 3.0, 3.0)])
    exact = _cast(boxes)
    on_box = exact.hit == 0
    assert on_box.sum() > 100
    np.testing.assert_allclose(exact.points_world[on_box, 0], 10.0, atol=1e-9)
    noisy = _cast(boxes, noise_m=0.02)
    x = noisy.points_world[noisy.hit == 0, 0]
    assert abs(np.median(x) - 10.0) < 0.005
    assert 0.01 < np.std(x) < 0.03
    # In the sensor frame the face is 10 m along lidar +y (the ego's forward axis).
    np.testing.assert_allclose(exact.points_lidar[on_box, 1], 10.0, atol=1e-4)


def test_hidden_object_returns_nothing() -> None:
    front = _box(10.0, 0.0, 2.0, 6.0, 5.0)
    hidden = _box(20.0, 0.0, 2.0, 2.0, 2.0)
    res = _cast(np.array([front, hidden]))
    assert np.count_nonzero(res.hit == 1) == 0
    assert res.expected_rays[1] > 20 and res.visible_rays[1] == 0
    alone = _cast(np.array([hidden]))
    assert np.count_nonzero(alone.hit == 0) > 20


def test_ring_is_the_beam_index_sorted_by_elevation() -> None:
    res = _cast(np.array([_box(30.0, 0.0, 2.0, 60.0, 40.0)]))
    p = res.points_lidar.astype(np.float64)
    elevation = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]))
    rings = p[:, 4].astype(int)
    assert set(rings) == set(range(32))
    for k in range(32):
        err = np.abs(elevation[rings == k] - rig.BEAM_ELEVATION_RAD[k])
        assert err.max() < 1e-4, k
    assert np.all(np.diff(rig.BEAM_ELEVATION_RAD) > 0)
    assert math.isclose(math.degrees(rig.BEAM_ELEVATION_RAD[0]), -30.67)
    assert math.isclose(math.degrees(rig.BEAM_ELEVATION_RAD[-1]), 10.67)


def test_flat_ground_ring_ranges() -> None:
    res = _cast(np.zeros((0, 10)))
    p = res.points_lidar.astype(np.float64)
    r = np.hypot(p[:, 0], p[:, 1])
    ring0 = r[p[:, 4] == 0]
    np.testing.assert_allclose(ring0, 1.84 / math.tan(math.radians(30.67)), rtol=1e-6)
    assert np.all(p[:, 4] < 24)  # beams at or above the horizon never meet flat ground
    assert r.max() <= rig.LIDAR_MAX_RANGE_M


def test_moving_box_is_smeared_by_the_revolution() -> None:
    # A box moving at 10 m/s sideways: returns fired earlier see it where it was then.
    box = _box(15.0, 0.0, 4.0, 2.0, 2.0)
    box[7] = 0.0
    box[8] = 10.0
    res = _cast(np.array([box]))
    pts = res.points_world[res.hit == 0]
    # Fired about 25 ms before the sweep timestamp (the front is mid-revolution).
    assert abs(np.mean(pts[:, 1]) - (-0.25)) < 0.15


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cast_kernel_matches_numpy_twin(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ground = make_ground_params(rng)
    steps = _sensor_steps(z=1.84 + float(ground[0, 0]))
    sub = slice(0, rig.AZIMUTH_STEPS, 9)
    dirs = np.ascontiguousarray(
        np.einsum("aij,abj->abi", steps[sub, :3, :3], lidar.beam_directions_lidar()[sub])
    )
    origins = np.ascontiguousarray(steps[sub, :3, 3])
    dt = np.ascontiguousarray(rig.firing_time_offset_us()[sub] / 1e6)
    n = 30
    boxes = np.zeros((n, 10))
    boxes[:, 0:2] = rng.uniform(-40.0, 40.0, size=(n, 2))
    boxes[:, 3] = rng.uniform(-math.pi, math.pi, size=n)
    boxes[:, 4:7] = rng.uniform(0.5, 8.0, size=(n, 3))
    boxes[:, 2] = 0.5 * boxes[:, 6] + rng.uniform(-0.5, 0.5, size=n)
    boxes[:, 7:9] = rng.uniform(-15.0, 15.0, size=(n, 2))
    boxes[:, 9] = rng.uniform(-0.5, 0.5, size=n)
    far = np.hypot(boxes[:, 0], boxes[:, 1]) > 4.0
    boxes = np.ascontiguousarray(boxes[far])
    travel = np.hypot(boxes[:, 7], boxes[:, 8]) * 0.05
    radius = 0.5 * np.hypot(boxes[:, 4], boxes[:, 5]) + travel + raycast.CULL_MARGIN_M
    shape = dirs.shape[:2]
    out_r, out_h, out_c = np.empty(shape), np.empty(shape, np.int32), np.empty(shape)
    expected = np.zeros(len(boxes), np.int64)
    # every third box porous (vegetation), the rest solid
    porosity = np.where(np.arange(len(boxes)) % 3 == 0, 0.8, 0.0)
    porous_u = 1.0 - rng.uniform(size=shape)
    raycast.cast_sweep_kernel(
        origins, dirs, dt, boxes, radius, ground, 70.0, 23, out_r, out_h, out_c, expected,
        porosity, porous_u,
    )  # fmt: skip
    ref_r, ref_h, ref_c, ref_e = raycast.cast_sweep_numpy(
        origins, dirs, dt, boxes, ground, 70.0, porosity, porous_u
    )
    np.testing.assert_array_equal(out_h, ref_h)
    finite = np.isfinite(ref_r)
    np.testing.assert_array_equal(np.isfinite(out_r), finite)
    np.testing.assert_allclose(out_r[finite], ref_r[finite], atol=1e-5)
    np.testing.assert_allclose(out_c, ref_c, atol=1e-6)
    np.testing.assert_array_equal(expected, ref_e)
    assert (ref_h >= 0).sum() > 50 and (ref_h == raycast.HIT_GROUND).sum() > 50
    assert np.isin(ref_h, np.flatnonzero(porosity > 0)).sum() > 5  # porous boxes are hit too

    noise = rng.standard_normal(shape) * 0.02
    keep_u = rng.uniform(size=shape)
    inten = rng.uniform(0.8, 1.2, size=shape)
    ref_pose = np.linalg.inv(steps[-1])
    k = len(out_r.ravel())
    pts, world, hit = np.empty((k, 5), np.float32), np.empty((k, 3)), np.empty(k, np.int32)
    count = lidar.assemble_points_kernel(
        origins, dirs, out_r, out_h, out_c, noise, keep_u, inten, 0.05,
        np.full(len(boxes), 70.0), ref_pose, pts, world, hit,
    )  # fmt: skip
    twin = lidar.assemble_points_numpy(
        origins, dirs, out_r, out_h, out_c, noise, keep_u, inten, 0.05,
        np.full(len(boxes), 70.0), ref_pose,
    )  # fmt: skip
    assert count == len(twin[0])
    np.testing.assert_allclose(pts[:count], twin[0], atol=1e-4)
    np.testing.assert_allclose(world[:count], twin[1], atol=1e-9)
    np.testing.assert_array_equal(hit[:count], twin[2])


def test_ray_ground_kernel_matches_numpy_twin() -> None:
    rng = np.random.default_rng(5)
    ground = make_ground_params(rng)
    n = 500
    origins = np.column_stack([rng.uniform(0, 400, n), rng.uniform(0, 400, n), np.zeros(n)])
    origins[:, 2] = ground_height_m(ground, origins[:, 0], origins[:, 1]) + 1.8
    d = rng.normal(size=(n, 3))
    d[:, 2] = -np.abs(d[:, 2]) * 0.3
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    fast = np.array(
        [ray_ground_distance(ground, *o, *v, 70.0) for o, v in zip(origins, d, strict=True)]
    )
    slow = ray_ground_distance_numpy(ground, origins, d, 70.0)
    np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(slow))
    np.testing.assert_allclose(fast[np.isfinite(fast)], slow[np.isfinite(slow)], atol=1e-5)
    hit = origins + fast[:, None] * d
    ok = np.isfinite(fast)
    np.testing.assert_allclose(
        hit[ok, 2], ground_height_m(ground, hit[ok, 0], hit[ok, 1]), atol=1e-5
    )
    assert ok.sum() > 100


_finite = st.floats(-30.0, 30.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(
    origin=st.tuples(_finite, _finite, st.floats(0.0, 5.0)),
    direction=st.tuples(_finite, _finite, _finite).filter(lambda d: np.linalg.norm(d) > 1e-3),
    box=st.tuples(
        _finite, _finite, st.floats(0.0, 3.0), st.floats(-4.0, 4.0),
        st.floats(0.2, 10.0), st.floats(0.2, 10.0), st.floats(0.2, 10.0),
    ),
)  # fmt: skip
def test_ray_box_entry_matches_numpy_twin(origin, direction, box) -> None:
    d = np.array(direction) / np.linalg.norm(direction)
    t, cos_in = raycast.ray_box_entry(*origin, *d, *box[:4], *(0.5 * np.array(box[4:])))
    t_ref, cos_ref = raycast.ray_box_entry_numpy(
        np.array([origin]), d[None], np.array([box], dtype=np.float64)
    )
    if np.isinf(t_ref[0]):
        assert np.isinf(t)
    else:
        assert t == pytest.approx(t_ref[0], abs=1e-9)
        assert cos_in == pytest.approx(cos_ref[0], abs=1e-9)
        # The entry point lies on the box surface.
        p = np.array(origin) + t * d - np.array(box[:3])
        c, s = math.cos(box[3]), math.sin(box[3])
        local = np.array([c * p[0] + s * p[1], -s * p[0] + c * p[1], p[2]])
        excess = np.abs(local) - 0.5 * np.array(box[4:])
        assert abs(excess.max()) < 1e-6


def _cast_with(boxes: np.ndarray, **kwargs) -> lidar.SweepReturns:  # type: ignore[no-untyped-def]
    steps = _sensor_steps()
    return lidar.cast_sweep(
        world_from_lidar_steps=steps,
        lidar_from_world_ref=np.linalg.inv(steps[-1]),
        step_dt_s=rig.firing_time_offset_us() / 1e6,
        boxes=boxes,
        box_intensity=np.full(len(boxes), 80.0),
        ground_params=FLAT,
        rng=np.random.default_rng(1),
        range_noise_m=0.0,
        **kwargs,
    )


def test_porous_box_stops_rays_inside_at_an_exponential_depth_or_lets_them_through() -> None:
    # a 4 m deep hedge whose near face is 10 m ahead, 2 m high, a wall 20 m ahead behind it
    hedge = _box(12.0, 0.0, 4.0, 6.0, 2.0)
    wall = _box(20.5, 0.0, 1.0, 30.0, 6.0)
    boxes = np.array([hedge, wall])
    solid = _cast_with(boxes, dropout=0.0)
    porous = _cast_with(boxes, dropout=0.0, box_porosity_per_m=np.array([0.5, 0.0]))
    x = porous.points_world[porous.hit == 0, 0]
    assert x.size > 50 and (x >= 10.0 - 1e-9).all() and (x <= 14.0 + 1e-9).all()
    # depth into it: exponential of rate 0.5 truncated at 4 m (mean 1.37 m)
    assert 1.1 < np.mean(x - 10.0) < 1.7
    # rays that passed through reach the wall behind, low down where the hedge is
    low_wall = (porous.hit == 1) & (porous.points_world[:, 2] < 1.5)
    solid_low_wall = (solid.hit == 1) & (solid.points_world[:, 2] < 1.5)
    behind = np.abs(porous.points_world[:, 1]) < 2.0
    assert np.count_nonzero(low_wall & behind) > 10
    assert np.count_nonzero(solid_low_wall & behind) == 0


@pytest.mark.parametrize(("p", "run"), [(0.05, 3.0), (0.2, 6.0)])
def test_dropout_runs_have_the_asked_fraction_and_run_length(p: float, run: float) -> None:
    u = np.random.default_rng(3).uniform(size=(20_000, 8))
    out = np.empty(u.shape, bool)
    lidar.dropout_runs_kernel(u, p, run, out)
    np.testing.assert_array_equal(out, lidar.dropout_runs_numpy(u, p, run))
    assert abs(out.mean() - p) < 0.15 * p
    starts = (out[1:] & ~out[:-1]).sum()
    assert abs(out[1:].sum() / starts - run) < 0.15 * run


def test_dropout_in_runs_and_reflections_below_the_ground() -> None:
    empty = np.zeros((0, 10))
    base = _cast_with(empty, dropout=0.0)
    runs = _cast_with(empty, dropout=0.1, dropout_run_beams=4.0)
    assert abs(1 - len(runs.points_lidar) / len(base.points_lidar) - 0.1) < 0.03
    refl = _cast_with(empty, dropout=0.0, reflection_fraction=0.05, reflection_max_m=10.0)
    below = refl.points_world[:, 2] < -0.2
    assert abs(below.mean() - 0.05) < 0.02  # flat ground: every detour lands below it
    # the detours' extra range past the ground, along the beam, is U(1, 10) m
    d = refl.points_world[below] - [0.0, 0.0, 1.84]
    r = np.linalg.norm(d, axis=1)
    extra = r - r * 1.84 / -d[:, 2]  # the beam meets the ground at 1.84 / sin(-elevation)
    assert extra.min() > 1.0 - 1e-6 and extra.max() < 10.0 + 1e-6
    assert 4.0 < extra.mean() < 7.0


def test_reflections_only_at_grazing_incidence() -> None:
    """With ``reflection_max_cos`` a detour needs a grazing ray: on flat ground only the
    beams that meet it at an incidence cosine (the sine of their depression) below the
    limit come back below it, the far ground, at the asked fraction of those beams."""
    empty = np.zeros((0, 10))
    base = _cast_with(empty, dropout=0.0)
    refl = _cast_with(
        empty, dropout=0.0, reflection_fraction=0.2, reflection_max_m=10.0, reflection_max_cos=0.15
    )
    below = refl.points_world[:, 2] < -1e-6
    d = refl.points_world - [0.0, 0.0, 1.84]
    incidence_cos = -d[:, 2] / np.linalg.norm(d, axis=1)  # flat ground: the depression's sine
    assert below.sum() > 100 and (incidence_cos[below] < 0.15).all()
    grazing = (base.points_world[:, 2] > -1e-6) & (
        -(base.points_world[:, 2] - 1.84) / np.linalg.norm(base.points_world - [0, 0, 1.84], axis=1)
        < 0.15
    )
    assert abs(below.sum() / grazing.sum() - 0.2) < 0.04
    # the default (1) keeps every return eligible: the same sweep as without the option
    same = _cast_with(empty, dropout=0.0, reflection_fraction=0.05, reflection_max_m=10.0)
    also = _cast_with(
        empty, dropout=0.0, reflection_fraction=0.05, reflection_max_m=10.0, reflection_max_cos=1.0
    )
    np.testing.assert_array_equal(same.points_lidar, also.points_lidar)
