"""Inverse sensor model: kernels against numpy twins, and its behaviour on made-up sweeps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dogm_pipeline.filter import FilterConfig, FilterError, InverseSensorModel
from dogm_pipeline.filter import sensor_kernels as S
from dogm_pipeline.filter import sensor_kernels_reference as SR
from dogm_pipeline.filter.config import SensorModelConfig

LIDAR_Z = 1.84


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    t = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:2, 3] = [x, y]
    return t


def _ego_from_lidar() -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = [0.94, 0.0, LIDAR_Z]
    return t


def _sweep(slope: float = 0.0, wall_x: float = 10.0, ego_returns: bool = True) -> np.ndarray:
    """Points in the LiDAR frame: ground rings on z = slope * x (ego frame), a wall at
    x = wall_x (|y| < 5, 0..2 m high), some returns on the ego car's roof."""
    pts = []
    az = np.radians(np.arange(0, 360, 0.33))
    for r in np.geomspace(3.0, 35.0, 24):
        x, y = r * np.cos(az), r * np.sin(az)
        pts.append(np.stack([x, y, slope * (x + 0.94) - LIDAR_Z], 1))
    g = np.concatenate(pts)
    shadow = (g[:, 0] > wall_x) & (np.abs(g[:, 1]) < 5 * g[:, 0] / wall_x)
    g = g[~shadow]
    yy, zz = np.meshgrid(np.linspace(-5, 5, 300), np.linspace(0.1, 2.0, 8))
    wall = np.stack(
        [np.full(yy.size, wall_x), yy.ravel(), zz.ravel() - LIDAR_Z + slope * (wall_x + 0.94)], 1
    )
    parts = [g, wall]
    if ego_returns:
        parts.append(np.array([[0.5, 0.3, -0.3], [-1.5, -0.5, -0.5], [1.5, 0.8, -0.4]]))
    return np.concatenate(parts).astype(np.float32)


@pytest.fixture(scope="module")
def model() -> InverseSensorModel:
    return InverseSensorModel(FilterConfig.small())


def _cell(cfg: FilterConfig, center: tuple[float, float], wx: float, wy: float) -> tuple[int, int]:
    half = 0.5 * cfg.size_cells * cfg.resolution_m
    return int((half - (wx - center[0])) / cfg.resolution_m), int(
        (half - (wy - center[1])) / cfg.resolution_m
    )


@pytest.mark.parametrize("slope", [0.0, 0.06])
def test_wall_is_occupied_free_before_unknown_behind(model, slope):
    cfg = model.config
    wfe = _pose(100.0, 50.0, 0.4)
    efl = _ego_from_lidar()
    center = (100.0 + 0.05, 50.0 - 0.07)
    z_occ, z_free = model.measure(_sweep(slope), wfe, efl, center)
    assert z_occ.shape == (cfg.size_cells,) * 2
    assert (z_occ >= 0).all() and (z_free >= 0).all() and (z_occ + z_free <= 1 + 1e-6).all()
    wfl = wfe @ efl

    def world(xl: float, yl: float) -> tuple[float, float]:
        p = wfl @ np.array([xl, yl, 0.0, 1.0])
        return p[0], p[1]

    r, c = _cell(cfg, center, *world(10.0, 0.0))
    assert z_occ[r - 1 : r + 2, c - 1 : c + 2].max() > 0.8  # wall
    r, c = _cell(cfg, center, *world(6.0, 0.5))
    assert z_free[r, c] > 0.7 and z_occ[r, c] < 0.01  # before the wall
    r, c = _cell(cfg, center, *world(14.0, 0.0))
    assert z_free[r, c] < 0.01 and z_occ[r, c] < 0.01  # shadow: unknown
    r, c = _cell(cfg, center, *world(-8.0, 3.0))
    assert z_free[r, c] > 0.7  # free ground behind the ego (slope is not an obstacle)
    # nothing occupied away from the wall: no ground point became an obstacle
    far = np.ones_like(z_occ, dtype=bool)
    r, c = _cell(cfg, center, *world(10.0, 0.0))
    far[max(r - 40, 0) : r + 40, max(c - 40, 0) : c + 40] = False
    assert z_occ[far].max() < 0.5


@pytest.mark.parametrize("all_returns", [False, True])
def test_an_obstacle_behind_a_low_one_is_occupied_with_every_return(all_returns):
    """A low kerb-high box at 6 m in front of the wall: the wall's higher returns in the
    same azimuth bins are seen past it; only the nearest-return model loses them."""
    cfg = FilterConfig.small(sensor=SensorModelConfig(occupy_all_returns=all_returns))
    model = InverseSensorModel(cfg)
    yy, zz = np.meshgrid(np.linspace(-1.0, 1.0, 200), np.linspace(0.3, 0.6, 3))
    low = np.stack([np.full(yy.size, 6.0), yy.ravel(), zz.ravel() - LIDAR_Z], 1)
    pts = np.concatenate([_sweep(), low.astype(np.float32)])
    wfe = _pose(0.0, 0.0, 0.0)
    z_occ, z_free = model.measure(pts, wfe, _ego_from_lidar(), (0.0, 0.0))
    r, c = _cell(cfg, (0.0, 0.0), 0.94 + 6.0, 0.0)
    assert z_occ[r - 1 : r + 2, c - 1 : c + 2].max() > 0.8  # the low box
    r, c = _cell(cfg, (0.0, 0.0), 0.94 + 10.0, 0.0)
    wall = z_occ[r - 1 : r + 2, c - 1 : c + 2].max()
    assert (wall > 0.8) if all_returns else (wall < 0.01)
    r, c = _cell(cfg, (0.0, 0.0), 0.94 + 8.0, 0.0)
    assert z_free[r, c] < 0.01  # free space still ends at the nearest obstacle


def test_ego_vehicle_returns_are_dropped(model):
    efl = _ego_from_lidar()
    pts = _sweep()
    rel = np.empty((pts.shape[0], 3))
    keep = np.empty(pts.shape[0], bool)
    S.points_kernel(
        pts,
        np.ascontiguousarray(efl[:3]),
        np.ascontiguousarray(efl[:3]),
        model.ego_box,
        1.0,
        rel,
        keep,
    )
    assert not keep[-3:].any() and keep[:-3].mean() > 0.99


def test_lidar_far_from_grid_centre_raises(model):
    with pytest.raises(FilterError, match="grid centre"):
        model.measure(_sweep(), _pose(0, 0, 0), _ego_from_lidar(), (30.0, 0.0))


def test_lut_matches_direct_polar_coordinates(model):
    cfg = model.config
    lut = model.lut
    s = lut.shape[0]
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, s, 500), rng.integers(0, s, 500)
    half = 0.5 * s * cfg.resolution_m
    x = half - (i + 0.5) * cfg.resolution_m
    y = half - (j + 0.5) * cfg.resolution_m
    na = model.num_azimuth
    a = np.floor((np.arctan2(y, x) + math.pi) / (2 * math.pi / na)).astype(int) % na
    k = np.floor(np.hypot(x, y) / cfg.sensor.range_resolution_m).astype(int)
    want = np.where(k < model.num_range, k * na + a, -1)
    np.testing.assert_array_equal(lut[i, j], want)


def test_sensor_kernels_match_twins(model):
    cfg = model.config
    sc = cfg.sensor
    efl = _ego_from_lidar()
    wfl = _pose(5.0, 2.0, -0.7) @ efl
    rfl = wfl[:3].copy()
    rfl[0, 3] -= 5.0
    rfl[1, 3] -= 2.0
    pts = _sweep(0.03)
    rel = np.empty((pts.shape[0], 3))
    keep = np.empty(pts.shape[0], bool)
    S.points_kernel(
        pts, np.ascontiguousarray(efl[:3]), rfl, model.ego_box, sc.min_range_m, rel, keep
    )
    r_rel, r_keep = SR.points_reference(pts, efl[:3], rfl, model.ego_box, sc.min_range_m)
    np.testing.assert_allclose(rel, r_rel, atol=1e-9)
    np.testing.assert_array_equal(keep, r_keep)
    ng = model.ground_cells
    ground = np.zeros((ng, ng))
    gargs = (sc.ground_cell_m, sc.ground_percentile, sc.ground_min_points, sc.ground_max_step_m)
    # a nest of below-ground returns (reflections) in one coarse cell ahead
    low = np.array([[8.0 + 0.02 * i, 0.3, -7.0] for i in range(40)])
    rel_low = np.concatenate([rel, low])
    keep_low = np.concatenate([keep, np.ones(len(low), bool)])
    S.ground_kernel(rel, keep, ng, *gargs, True, ground)
    at = (np.array([8.0, 10.0, 8.0]), np.array([0.3, 0.3, 2.3]))  # the nest and around it
    clean = SR.ground_at_reference(ground, sc.ground_cell_m, *at)
    for reject in (False, True):
        S.ground_kernel(rel_low, keep_low, ng, *gargs, reject, ground)
        r_ground = SR.ground_reference(rel_low, keep_low, ng, *gargs, reject)
        np.testing.assert_allclose(ground, r_ground, atol=1e-9)
        # rejected, the ground under and around the nest stays where the ground is
        near = SR.ground_at_reference(ground, sc.ground_cell_m, *at)
        assert (np.abs(near - clean).max() < 0.05) == reject, near - clean
    S.ground_kernel(rel, keep, ng, *gargs, True, ground)
    na = model.num_azimuth
    r_obs = np.zeros(na)
    r_gnd = np.zeros(na)
    args = (
        sc.ground_cell_m,
        sc.obstacle_min_height_m,
        sc.obstacle_max_height_m,
        sc.below_ground_m,
        2 * math.pi / na,
        2,
    )
    nr = model.num_range
    gauss = (sc.range_resolution_m, sc.occupied_mass, sc.occupied_sigma_m)
    occ_polar = np.zeros((na, nr), np.float32)
    S.polar_extremes_kernel(rel, keep, ground, *args, r_obs, r_gnd, *gauss, occ_polar)
    ro, rg, op = SR.polar_extremes_reference(rel, keep, ground, *args, na, *gauss, nr)
    np.testing.assert_allclose(r_obs, ro, atol=1e-9)
    np.testing.assert_allclose(r_gnd, rg, atol=1e-9)
    np.testing.assert_allclose(occ_polar, op, atol=1e-6)
    assert occ_polar.max() > 0.9
    # without the every-return grid the extremes are the same
    S.polar_extremes_kernel(
        rel, keep, ground, *args, r_obs, r_gnd, *gauss, np.zeros((0, 0), np.float32)
    )
    np.testing.assert_array_equal(r_obs, ro)
    # the points run in chunks merged by min / max: any order of the points gives the
    # same bits (so does any thread count)
    perm = np.random.default_rng(1).permutation(len(rel))
    ro2, rg2, op2 = np.zeros(na), np.zeros(na), np.zeros((na, nr), np.float32)
    S.polar_extremes_kernel(rel[perm], keep[perm], ground, *args, ro2, rg2, *gauss, op2)
    S.polar_extremes_kernel(rel, keep, ground, *args, r_obs, r_gnd, *gauss, occ_polar)
    for got, want_ in ((ro2, r_obs), (rg2, r_gnd), (op2, occ_polar)):
        np.testing.assert_array_equal(got, want_)
    # without the every-return grid the points run in several chunks (len(rel) > 8192)
    assert len(rel) > 2 * 4096
    no_grid = np.zeros((0, 0), np.float32)
    S.polar_extremes_kernel(rel[perm], keep[perm], ground, *args, ro2, rg2, *gauss, no_grid)
    np.testing.assert_array_equal(ro2, r_obs)
    np.testing.assert_array_equal(rg2, r_gnd)
    polar = np.zeros((model.num_range, na, 2), np.float32)
    margs = (
        sc.range_resolution_m,
        sc.occupied_mass,
        sc.occupied_sigma_m,
        sc.free_mass,
        sc.mass_clip,
    )
    for extra in (np.zeros((0, 0), np.float32), occ_polar):
        S.polar_masses_kernel(r_obs, r_gnd, *margs, extra, polar)
        want = SR.polar_masses_reference(r_obs, r_gnd, nr, *margs, extra if extra.size else None)
        np.testing.assert_allclose(polar, want, atol=1e-6)
    size = cfg.size_cells
    zo = np.zeros((size, size), np.float32)
    zf = np.zeros((size, size), np.float32)
    S.cartesian_kernel(model.lut, 3, 7, polar.reshape(-1, 2), zo, zf)
    ro2, rf2 = SR.cartesian_reference(model.lut, 3, 7, polar.reshape(-1, 2), size, size)
    np.testing.assert_array_equal(zo, ro2)
    np.testing.assert_array_equal(zf, rf2)


def test_fused_polar_grid_kernel_matches_polar_then_cartesian(model):
    sc = model.config.sensor
    rng = np.random.default_rng(1)
    na = model.num_azimuth
    r_obs = np.where(rng.random(na) < 0.6, rng.uniform(2, 50, na), np.inf)
    r_gnd = np.where(rng.random(na) < 0.7, rng.uniform(0, 40, na), -1.0)
    margs = (
        sc.range_resolution_m,
        sc.occupied_mass,
        sc.occupied_sigma_m,
        sc.free_mass,
        sc.mass_clip,
    )
    occ_polar = np.where(
        rng.random((na, model.num_range)) < 0.01, rng.uniform(0, 0.95, (na, model.num_range)), 0
    ).astype(np.float32)
    size = model.config.size_cells
    for extra in (np.zeros((0, 0), np.float32), occ_polar):
        polar = SR.polar_masses_reference(
            r_obs, r_gnd, model.num_range, *margs, extra if extra.size else None
        )
        want = SR.cartesian_reference(model.lut, 5, 2, polar.reshape(-1, 2), size, size)
        zo = np.zeros((size, size), np.float32)
        zf = np.zeros((size, size), np.float32)
        S.polar_grid_kernel(
            model.lut_range, model.lut_az, 5, 2, r_obs, r_gnd, *margs, extra, zo, zf
        )
        np.testing.assert_allclose(zo, want[0], atol=1e-6)
        np.testing.assert_allclose(zf, want[1], atol=1e-6)
