"""Grid placement (ego shift by whole cells, sub-cell remainder), config, output frames."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.filter import (
    DogmFrame,
    FilterConfig,
    FilterError,
    ParticleFilter,
    frame_from_filter,
)
from dogm_pipeline.filter.particle_filter import shift_grid
from dogm_pipeline.geometry import world_vectors_to_grid_channels


def test_37_moves_of_0027_shift_9_cells_and_keep_0099():
    cfg = FilterConfig.small(resolution_m=0.1, size_cells=32, num_persistent=100, num_birth=10)
    pf = ParticleFilter(cfg)
    x = 0.0
    pf.place_grid(x, 0.0)
    total = 0
    for _ in range(37):
        x += 0.027
        dkx, dky = pf.place_grid(x, 0.0)
        total += dkx
        assert dky == 0
    assert total == 9
    pose = pf.grid_pose()
    assert math.isclose(x - pose.x_m, 0.099, abs_tol=1e-9)


@pytest.mark.parametrize("dk", [(0, 0), (1, 0), (0, -1), (3, 2), (-5, 4)])
def test_integer_shift_is_exact_for_grids_and_particles(dk):
    cfg = FilterConfig.small(size_cells=32, num_persistent=5000, num_birth=500, accel_noise_mps2=0.0,
                             free_discount=1.0, birth_narrow_weight=1.0, birth_narrow_std_mps=0.0)  # fmt: skip
    pf = ParticleFilter(cfg)
    pf.place_grid(0.0, 0.0)
    rng = np.random.default_rng(0)
    z_occ = np.where(rng.random((32, 32)) < 0.1, 0.9, 0.0).astype(np.float32)
    z_free = np.where(z_occ == 0, 0.6, 0.0).astype(np.float32)
    pf.step(z_occ, z_free, 0)
    m_free0 = pf.m_free.reshape(32, 32).copy()
    x0, y0, *_ = (a.copy() for a in pf.particles())
    c0 = pf.grid_pose()
    res = cfg.resolution_m
    pf.place_grid(dk[0] * res + 1e-9, dk[1] * res + 1e-9)
    vac = np.zeros((32, 32), np.float32)
    pf.step(vac, vac, 100_000)
    c1 = pf.grid_pose()
    assert math.isclose(c1.x_m - c0.x_m, dk[0] * res, abs_tol=1e-12)
    np.testing.assert_array_equal(pf.m_free.reshape(32, 32), shift_grid(m_free0, *dk))
    # every predicted particle stayed at its world position (velocity 0, no noise); those
    # that fall outside the shifted grid are gone
    x1, y1, *_ = pf.persistent()
    half = 0.5 * cfg.size_cells * res
    lx = x0.astype(np.float64) + c0.x_m - c1.x_m
    ly = y0.astype(np.float64) + c0.y_m - c1.y_m
    inside = (np.abs(lx) < half) & (np.abs(ly) < half)
    np.testing.assert_allclose(
        np.sort(x1.astype(np.float64) + c1.x_m), np.sort(lx[inside] + c1.x_m), atol=1e-5
    )
    np.testing.assert_allclose(
        np.sort(y1.astype(np.float64) + c1.y_m), np.sort(ly[inside] + c1.y_m), atol=1e-5
    )


def test_shift_grid_round_trip_and_fill():
    g = np.arange(36, dtype=np.float32).reshape(6, 6)
    s = shift_grid(g, 2, -1)
    assert s[2, 0] == g[0, 1] and (s[:2] == 0).all() and (s[:, -1] == 0).all()
    np.testing.assert_array_equal(shift_grid(s, -2, 1)[:4, 1:], g[:4, 1:])
    assert (shift_grid(g, 6, 0) == 0).all()


@pytest.mark.parametrize("dtype", [np.float32, np.uint8])
def test_shift_grid_into_a_reused_buffer_equals_a_new_grid(dtype):
    """The filter moves its grids into a buffer it reuses: the same result as a new grid,
    for shifts inside, at and beyond the grid size, into a buffer holding old values."""
    g = np.random.default_rng(0).integers(1, 200, (7, 9)).astype(dtype)
    out = np.full_like(g, 99)
    for dkx in (-8, -7, -3, -1, 0, 1, 2, 6, 7, 12):
        for dky in (-10, -9, -4, 0, 3, 8, 9, 11):
            assert shift_grid(g, dkx, dky, out) is out
            np.testing.assert_array_equal(out, shift_grid(g, dkx, dky), err_msg=f"{dkx}, {dky}")


def test_config_round_trip_and_validation():
    cfg = FilterConfig.small(seed=3)
    d = json.loads(json.dumps(cfg.to_dict()))
    assert FilterConfig.from_dict(d) == cfg
    assert FilterConfig().size_cells == 800 and FilterConfig().num_persistent == 2_000_000
    with pytest.raises(ConfigError, match="unknown FilterConfig keys"):
        FilterConfig.from_dict({"bogus": 1})
    with pytest.raises(ConfigError, match="survival_prob"):
        FilterConfig(survival_prob=1.5)
    with pytest.raises(ConfigError, match="size_cells"):
        FilterConfig(size_cells=7)
    with pytest.raises(ConfigError, match="birth_prob"):
        FilterConfig(birth_prob=0.0)
    with pytest.raises(ConfigError, match="motion_model must be one of"):
        FilterConfig(motion_model="ctrv")
    with pytest.raises(ConfigError, match="max_accel_mps2"):
        FilterConfig(max_accel_mps2=1e-4)
    with pytest.raises(ConfigError, match="accel_tau_s"):
        FilterConfig(motion_model="ca", accel_tau_s=0.0)


def test_step_rejects_bad_input():
    cfg = FilterConfig.small(size_cells=16, num_persistent=100, num_birth=10)
    pf = ParticleFilter(cfg)
    z = np.zeros((16, 16), np.float32)
    with pytest.raises(FilterError, match="place_grid"):
        pf.step(z, z, 0)
    pf.place_grid(0, 0)
    with pytest.raises(FilterError, match="measurement grids"):
        pf.step(np.zeros((8, 8), np.float32), z, 0)
    pf.step(z, z, 10)
    with pytest.raises(FilterError, match="timestamps must increase"):
        pf.step(z, z, 10)


def test_frame_states_sum_to_one_and_velocity_channels():
    cfg = FilterConfig.small(size_cells=16, num_persistent=2000, num_birth=200)
    pf = ParticleFilter(cfg)
    pf.place_grid(3.0, -2.0)
    z_occ = np.zeros((16, 16), np.float32)
    z_occ[4:6, 4:6] = 0.9
    pf.step(z_occ, np.where(z_occ > 0, 0, 0.5).astype(np.float32), 0)
    fr = frame_from_filter(pf, 0, "tok")
    assert isinstance(fr, DogmFrame) and fr.grid_pose.yaw_rad == 0.0
    assert fr.states.shape == (4, 16, 16) and fr.states.dtype == np.float32
    np.testing.assert_allclose(fr.states.sum(0), 1.0, atol=1e-6)
    assert (fr.states >= 0).all()
    mean = pf.moments.mean_world_mps.reshape(2, 16, 16)
    want = world_vectors_to_grid_channels(np.moveaxis(mean, 0, -1), 0.0)
    np.testing.assert_allclose(np.moveaxis(fr.velocity, 0, -1), want, atol=1e-6)
    assert fr.velocity_valid.dtype == bool


def test_box_mask_window_matches_whole_grid():
    from dogm_pipeline.filter.perfect_sensor import box_mask, box_mask_reference
    from dogm_pipeline.geometry import GridSpec

    grid = GridSpec(size_cells=64, resolution_m=0.25)
    rng = np.random.default_rng(0)
    boxes = np.column_stack([rng.uniform(-12, 12, 30), rng.uniform(-12, 12, 30), rng.uniform(-4, 4, 30),
                             rng.uniform(0.3, 9, 30), rng.uniform(0.3, 4, 30)])  # fmt: skip
    center = (0.13, -0.4)
    np.testing.assert_array_equal(
        box_mask(grid, center, boxes), box_mask_reference(grid, center, boxes)
    )
    assert box_mask(grid, center, boxes).any()


@pytest.mark.parametrize("dtype", [np.float32, np.uint8, np.bool_])
def test_shift_grid_is_the_cellwise_definition_and_writes_every_cell(dtype) -> None:
    rng = np.random.default_rng(7)
    for _ in range(40):
        h, w = (int(v) for v in rng.integers(1, 12, 2))
        g = (rng.random((h, w)) * 10).astype(dtype)
        dkx, dky = (int(v) for v in rng.integers(-14, 15, 2))  # some beyond the grid
        want = np.zeros_like(g)
        for r in range(h):
            for c in range(w):
                if 0 <= r - dkx < h and 0 <= c - dky < w:
                    want[r, c] = g[r - dkx, c - dky]
        out = np.ones_like(g)  # garbage to be overwritten everywhere
        np.testing.assert_array_equal(shift_grid(g, dkx, dky, out), want)
        np.testing.assert_array_equal(out, want)
    strided = (rng.random((6, 8)) * 10).astype(dtype)[:, ::2]
    np.testing.assert_array_equal(shift_grid(strided, 0, 0), strided)
