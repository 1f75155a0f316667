"""Scenario tests with a perfect sensor at 20 Hz (boxes rasterised into masses directly)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from dogm_pipeline.filter import FilterConfig, ParticleFilter, frame_from_filter
from dogm_pipeline.filter.kernels_reference import cell_of
from dogm_pipeline.filter.particle_filter import shift_grid
from dogm_pipeline.filter.perfect_sensor import box_mask, perfect_measurement
from dogm_pipeline.geometry import grid_channels_to_world_vectors

DT_S = 0.05
HEADING = 0.5
SPEED = 10.0


@dataclass
class Record:
    t_s: float
    speed_err: float
    heading_err_deg: float
    static_box_max_dyn: float
    static_dyn_frac: float
    static_median_speed: float


def _ego(t: float, ego_speed: float, turn: bool) -> tuple[float, float, float]:
    if not turn or t <= 1.0:
        return ego_speed * t, 0.0, 0.0
    # straight for 1 s, then a left turn at 0.5 rad/s
    w = 0.5
    tt = t - 1.0
    x0 = ego_speed * 1.0
    return x0 + ego_speed / w * math.sin(w * tt), ego_speed / w * (1 - math.cos(w * tt)), w * tt


def _static_world(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cars = np.column_stack([rng.uniform(-20, 60, 40), rng.uniform(-30, 30, 40), rng.uniform(-np.pi, np.pi, 40),
                            np.full(40, 4.5), np.full(40, 2.0)])  # fmt: skip
    walls = np.array(
        [[20.0, 12.0, 0.0, 60.0, 0.5], [20.0, -12.0, 0.0, 60.0, 0.5], [45.0, 20.0, 1.2, 15.0, 0.5]]
    )
    world = np.concatenate([cars, walls])
    near_path = (np.abs(world[:, 1]) < 4) & (world[:, 0] > -5) & (world[:, 0] < 40)
    return world[~near_path]


def _box_mean_velocity(v, occ, grid, center, box) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Occupancy-weighted mean world velocity (2,) of the cells inside ``box`` (1, 5)."""
    m = box_mask(grid, center, box)
    wts = occ[m]
    return (v[m] * wts[:, None]).sum(0) / wts.sum()


def _run(
    ego_speed: float, *, turn: bool, with_mover: bool, steps: int = 41, seed: int = 0
) -> tuple[list[Record], ParticleFilter]:
    cfg = FilterConfig.small(seed=seed)
    pf = ParticleFilter(cfg)
    static = _static_world() if turn else np.array([[10.0, 10.0, 0.3, 4.5, 2.0]])
    out = []
    first_seen = np.full(len(static), np.inf)
    # seconds each cell has been inside the grid (cells entering at the border start at 0)
    age_s = np.zeros(cfg.grid.shape, np.float32)
    for k in range(steps):
        t = k * DT_S
        ex, ey, _ = _ego(t, ego_speed, turn)
        mover = np.array(
            [
                [
                    5 + SPEED * t * math.cos(HEADING),
                    -8 + SPEED * t * math.sin(HEADING),
                    HEADING,
                    4.5,
                    2.0,
                ]
            ]
        )
        boxes = np.concatenate([mover, static]) if with_mover else static
        dk = pf.place_grid(ex, ey)
        age_s = shift_grid(age_s + np.float32(DT_S if k else 0.0), *dk)
        pose = pf.grid_pose()
        z_occ, z_free = perfect_measurement(cfg.grid, (pose.x_m, pose.y_m), boxes)
        pf.step(z_occ, z_free, int(round(t * 1e6)))
        fr = frame_from_filter(pf, int(t * 1e6), "")
        # per-cycle invariants
        assert np.isfinite(fr.states).all() and np.isfinite(fr.velocity).all()
        assert (fr.states >= -1e-7).all() and (fr.states <= 1 + 1e-6).all()
        np.testing.assert_allclose(fr.states.sum(0), 1.0, atol=1e-5)
        assert (pf.m_occ >= 0).all() and (pf.m_occ <= 1).all() and (pf.m_free >= 0).all()
        x, y, _, _, w = pf.particles()
        cells = cell_of(
            x, y, 0.5 * cfg.size_cells * cfg.resolution_m, 1 / cfg.resolution_m, cfg.size_cells
        )
        assert (cells >= 0).all() and (np.diff(cells) >= 0).all()  # kept in cell order
        sums = np.bincount(cells, weights=w.astype(np.float64), minlength=pf.ncells)
        has = sums > 0
        np.testing.assert_allclose(sums[has], pf.m_occ[has], atol=1e-6)  # weight = mass / count
        center = (pose.x_m, pose.y_m)
        v = grid_channels_to_world_vectors(np.moveaxis(fr.velocity, 0, -1), 0.0)
        occ = fr.states[1] + fr.states[2]
        speed_err = heading_err = float("nan")
        if with_mover:
            vm = _box_mean_velocity(v, occ, cfg.grid, center, mover)
            speed_err = abs(float(np.hypot(*vm)) - SPEED)
            heading_err = math.degrees(abs(math.atan2(vm[1], vm[0]) - HEADING))
        # static cells count after their first second: the box has been in view for 1 s
        # and the cell itself has been inside the grid for 1 s
        seen_1s = np.zeros(cfg.grid.shape, dtype=bool)
        for i, box in enumerate(static):
            bm = box_mask(cfg.grid, center, box[None])
            if bm.any() and first_seen[i] == np.inf:
                first_seen[i] = t
            if t - first_seen[i] >= 1.0 - 1e-9:
                seen_1s |= bm
        ms = seen_1s & (age_s >= 1.0 - 1e-6) & (occ > 0.5)
        dyn = fr.states[2] > fr.states[1]
        out.append(
            Record(
                t_s=t,
                speed_err=speed_err,
                heading_err_deg=heading_err,
                static_box_max_dyn=float(fr.states[2][ms].max()) if ms.any() else 0.0,
                static_dyn_frac=float(dyn[ms].mean()) if ms.any() else 0.0,
                static_median_speed=float(np.median(np.hypot(v[ms][:, 0], v[ms][:, 1])))
                if ms.any()
                else 0.0,
            )
        )
    return out, pf


#: filter seeds every scenario runs with: a bar must hold for each, not for a lucky one
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def mover_runs() -> dict[tuple[float, int], list[Record]]:
    """(ego speed, seed) -> records; ego still and at 10 m/s, every seed."""
    return {
        (ego, seed): _run(ego, turn=False, with_mover=True, seed=seed)[0]
        for ego in (0.0, 10.0)
        for seed in SEEDS
    }


@pytest.fixture(scope="module")
def static_world_runs() -> dict[int, list[Record]]:
    out = {}
    for seed in SEEDS:
        recs, _ = _run(10.0, turn=True, with_mover=False, steps=61, seed=seed)
        out[seed] = [r for r in recs if r.t_s > 1.0]
        assert out[seed]
    return out


def _after_1s(recs: list[Record]) -> list[Record]:
    return [r for r in recs if r.t_s >= 1.0 - 1e-9]


def test_moving_box_heading_after_one_second(mover_runs):
    for key, recs in mover_runs.items():
        for rec in _after_1s(recs):
            assert rec.heading_err_deg < 5.0, (key, rec)


def test_moving_box_speed_converges(mover_runs):
    # regression bar, every seed, of the default output (rigid fusion, static refutation,
    # manoeuvre noise): 0.19-0.34 m/s at 1 s and 0.03-0.14 m/s at 2 s today (the cells'
    # particle means: 0.37-0.51 and 0.14-0.34)
    for key, recs in mover_runs.items():
        for rec in _after_1s(recs):
            assert rec.speed_err < 0.45, (key, rec)
        assert recs[-1].speed_err < 0.25, (key, recs[-1])


def test_moving_box_speed_error_below_half_mps_after_one_second(mover_runs):
    # 0.19-0.34 m/s with the static refutation (filter/refutation.py); 0.53-0.63 without:
    # the static hypotheses born at first sight then hold the box's rear cells
    for key, recs in mover_runs.items():
        for rec in _after_1s(recs):
            assert rec.speed_err < 0.5, (key, rec)


def test_static_box_never_dynamic_after_one_second(mover_runs):
    for key, recs in mover_runs.items():
        for rec in _after_1s(recs):
            assert rec.static_box_max_dyn < 0.5, (key, rec)


def test_static_world_under_one_percent_dynamic(static_world_runs):
    # every seed: at most 0.16 %
    for seed, recs in static_world_runs.items():
        for rec in recs:
            assert rec.static_dyn_frac < 0.01, (seed, rec)


def test_static_world_median_speed_below_0p2(static_world_runs):
    # exactly static particles (FilterConfig.static_particles) and a first cycle that draws
    # the whole particle budget: at most 0.05 m/s, every seed
    for seed, recs in static_world_runs.items():
        for rec in recs:
            assert rec.static_median_speed < 0.2, (seed, rec)


def _speeding_up_box_lag(motion_model: str, seed: int, manoeuvre_mps2: float = 0.0) -> float:
    """Box-mean speed minus the truth after 3 s of a box speeding up from 4 m/s at 2 m/s^2
    (perfect sensor, ego still), of the cells' particle means (no output fusion: this
    compares the motion models; without the manoeuvre noise unless given)."""
    cfg = FilterConfig.small(
        seed=seed,
        motion_model=motion_model,
        velocity_fusion="none",
        manoeuvre_accel_noise_mps2=manoeuvre_mps2,
    )
    pf = ParticleFilter(cfg)
    for k in range(61):
        t = k * DT_S
        s = 4.0 * t + t * t
        box = np.array(
            [[-10 + s * math.cos(HEADING), -8 + s * math.sin(HEADING), HEADING, 4.5, 2.0]]
        )
        pf.place_grid(0.0, 0.0)
        z_occ, z_free = perfect_measurement(cfg.grid, (0.0, 0.0), box)
        pf.step(z_occ, z_free, int(round(t * 1e6)))
    # the output of the last cycle only (t = 3 s)
    fr = frame_from_filter(pf, int(round(t * 1e6)), "")
    v = grid_channels_to_world_vectors(np.moveaxis(fr.velocity, 0, -1), 0.0)
    vm = _box_mean_velocity(v, fr.states[1] + fr.states[2], cfg.grid, (0.0, 0.0), box)
    return float(np.hypot(*vm)) - (4.0 + 2.0 * t)


def test_constant_acceleration_follows_a_speeding_up_box_closer():
    # both lag (the occupancy only tells velocities apart once they drifted by about the
    # box length: about 1.15 sqrt(a L)); today cv -2.61..-2.66, ca -2.30..-2.37 m/s at 3 s
    for seed in SEEDS:
        cv = _speeding_up_box_lag("cv", seed)
        ca = _speeding_up_box_lag("ca", seed)
        assert -3.0 < cv < -2.0 and ca > cv + 0.15, (seed, cv, ca)


def test_manoeuvre_noise_shortens_the_lag_of_a_speeding_up_box():
    # the default manoeuvre noise (10 m/s^2 in regions found moving): cv -2.61..-2.65 ->
    # -1.84..-1.98 m/s at 3 s
    default = FilterConfig().manoeuvre_accel_noise_mps2
    for seed in SEEDS:
        plain = _speeding_up_box_lag("cv", seed)
        noisy = _speeding_up_box_lag("cv", seed, default)
        assert noisy > plain + 0.4 and noisy < 0.0, (seed, plain, noisy)
