"""Rigid velocity fusion of the DOGM output (filter/fusion.py) on hand-made grids."""

from __future__ import annotations

import numpy as np
import pytest

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.filter import FilterConfig, ParticleFilter, frame_from_filter
from dogm_pipeline.filter.fusion import dynamic_regions, fuse_rigid_velocity
from dogm_pipeline.filter.perfect_sensor import perfect_measurement

SIZE = 40
FLOOR = 0.05


def _grids():
    st = np.zeros((4, SIZE, SIZE), np.float32)
    st[0] = 1.0
    vel = np.zeros((2, SIZE, SIZE), np.float32)
    cov = np.zeros((3, SIZE, SIZE), np.float32)
    valid = np.ones((SIZE, SIZE), bool)
    return st, vel, cov, valid


def _put(st, vel, cov, cells, *, dynamic, occ, v, c):
    for r, col in cells:
        st[:, r, col] = 0.0
        st[2 if dynamic else 1, r, col] = occ
        st[3, r, col] = 1.0 - occ
        vel[:, r, col] = v
        cov[:, r, col] = c


def _fused_by_hand(cells_params):
    """sum w S^-1 mu / sum w S^-1 with S = Sigma + FLOOR I, one region, by 2x2 algebra."""
    info = np.zeros((2, 2))
    vec = np.zeros(2)
    for w, mu, (a, b, c) in cells_params:
        s_inv = np.linalg.inv(np.array([[a + FLOOR, c], [c, b + FLOOR]]))
        info += w * s_inv
        vec += w * s_inv @ np.asarray(mu)
    return np.linalg.solve(info, vec)


def test_two_faces_of_an_l_shape_combine_what_each_observes():
    # face A (a row) observes u well and v badly; face B (a column) the other way round:
    # each alone is wrong, their information-weighted combination is close to (1, 2)
    st, vel, cov, valid = _grids()
    face_a = [(10, c) for c in range(10, 20)]
    face_b = [(r, 10) for r in range(11, 16)]
    _put(st, vel, cov, face_a, dynamic=True, occ=0.9, v=(1.0, 5.0), c=(0.01, 25.0, 0.0))
    _put(st, vel, cov, face_b, dynamic=True, occ=0.8, v=(-3.0, 2.0), c=(25.0, 0.01, 0.0))
    out = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=0)
    want = _fused_by_hand(
        [(0.9, (1.0, 5.0), (0.01, 25.0, 0.0))] * len(face_a)
        + [(0.8, (-3.0, 2.0), (25.0, 0.01, 0.0))] * len(face_b)
    )
    assert abs(want[0] - 1.0) < 0.1 and abs(want[1] - 2.0) < 0.1
    for r, c in face_a + face_b:
        np.testing.assert_allclose(out[:, r, c], want, rtol=1e-5)
    # cells outside the region are untouched, and the input is not modified
    vel[:, 30:33, 30] = 7.0
    out = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=0)
    labels, _ = dynamic_regions(st, valid, 0)
    np.testing.assert_array_equal(out[:, labels == 0], vel[:, labels == 0])
    assert vel[0, 10, 12] == np.float32(1.0)
    # the same for a velocity grid that is not C-ordered
    fortran = fuse_rigid_velocity(
        st, np.asfortranarray(vel), cov, valid, cov_floor_mps2=FLOOR, bridge_cells=0
    )
    np.testing.assert_array_equal(fortran, out)


def test_correlated_covariances_use_the_full_inverse():
    st, vel, cov, valid = _grids()
    cells = [(5, 5), (5, 6), (6, 6)]
    params = [(0.9, (2.0, 1.0), (1.0, 2.0, 0.8)), (0.6, (1.0, -1.0), (3.0, 0.5, -0.6)),
              (0.95, (0.5, 0.5), (0.2, 0.2, 0.1))]  # fmt: skip
    for (r, c), (w, mu, cv) in zip(cells, params, strict=True):
        _put(st, vel, cov, [(r, c)], dynamic=True, occ=w, v=mu, c=cv)
    out = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=0)
    want = _fused_by_hand(params)
    for r, c in cells:
        np.testing.assert_allclose(out[:, r, c], want, rtol=1e-5)


def test_separate_regions_keep_their_own_velocity_and_static_cells_are_untouched():
    st, vel, cov, valid = _grids()
    for row, v in ((2, (4.0, 0.0)), (20, (0.0, -3.0))):
        cells = [(row, c) for c in range(2, 6)]
        _put(st, vel, cov, cells, dynamic=True, occ=0.9, v=v, c=(1, 1, 0))
    # a static cell touching the first region, a dynamic cell without valid velocity, and a
    # dynamic cell whose occupied mass is below 0.5
    _put(st, vel, cov, [(3, 2)], dynamic=False, occ=0.9, v=(0.1, 0.1), c=(1, 1, 0))
    _put(st, vel, cov, [(3, 5)], dynamic=True, occ=0.9, v=(9.0, 9.0), c=(1, 1, 0))
    valid[3, 5] = False
    _put(st, vel, cov, [(1, 3)], dynamic=True, occ=0.4, v=(-7.0, 7.0), c=(1, 1, 0))
    out = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=1)
    np.testing.assert_allclose(out[:, 2, 2:6], np.array([[4.0] * 4, [0.0] * 4]), atol=1e-6)
    np.testing.assert_allclose(out[:, 20, 2:6], np.array([[0.0] * 4, [-3.0] * 4]), atol=1e-6)
    for r, c in ((3, 2), (3, 5), (1, 3)):
        np.testing.assert_array_equal(out[:, r, c], vel[:, r, c])


def test_bridging_joins_regions_across_small_gaps_only():
    st, vel, cov, valid = _grids()
    left = [(8, c) for c in range(2, 6)]
    right = [(8, c) for c in range(8, 12)]  # two empty cells between them
    _put(st, vel, cov, left, dynamic=True, occ=0.9, v=(2.0, 0.0), c=(1, 1, 0))
    _put(st, vel, cov, right, dynamic=True, occ=0.9, v=(4.0, 0.0), c=(1, 1, 0))
    labels0, n0 = dynamic_regions(st, valid, 0)
    labels1, n1 = dynamic_regions(st, valid, 1)
    assert n0 == 2 and labels0[8, 2] != labels0[8, 8]
    assert n1 == 1 and labels1[8, 2] == labels1[8, 8] and labels1[8, 7] == 0  # gap unlabelled
    far = [(8, c) for c in range(15, 19)]  # three empty cells after `right`
    _put(st, vel, cov, far, dynamic=True, occ=0.9, v=(9.0, 0.0), c=(1, 1, 0))
    assert dynamic_regions(st, valid, 1)[1] == 2
    st[:, 8, 15:19] = 0.0  # free again for the rest of the test
    st[0, 8, 15:19] = 1.0
    apart = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=0)
    joined = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=1)
    assert apart[0, 8, 2] == pytest.approx(2.0) and apart[0, 8, 8] == pytest.approx(4.0)
    assert joined[0, 8, 2] == pytest.approx(3.0) and joined[0, 8, 8] == pytest.approx(3.0)


def test_degenerate_and_non_finite_cells_are_left_out():
    st, vel, cov, valid = _grids()
    good = [(4, c) for c in range(4, 8)]
    _put(st, vel, cov, good, dynamic=True, occ=0.9, v=(2.0, 1.0), c=(0.5, 0.5, 0.0))
    # not a covariance (|cov| > sqrt(var_u var_v)): det <= 0 even with the floor
    _put(st, vel, cov, [(4, 8)], dynamic=True, occ=0.9, v=(-9.0, 9.0), c=(1.0, 1.0, 5.0))
    _put(st, vel, cov, [(4, 9)], dynamic=True, occ=0.9, v=(np.nan, 0.0), c=(0.5, 0.5, 0.0))
    _put(st, vel, cov, [(4, 10)], dynamic=True, occ=0.9, v=(3.0, 3.0), c=(np.inf, 0.5, 0.0))
    out = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=0)
    for r, c in good:
        np.testing.assert_allclose(out[:, r, c], [2.0, 1.0], rtol=1e-6)
    assert np.isnan(out[0, 4, 9]) and out[1, 4, 9] == 0.0  # left as it was
    np.testing.assert_array_equal(out[:, 4, 10], [3.0, 3.0])
    # a region of degenerate cells only keeps its cells' own velocities
    st2, vel2, cov2, valid2 = _grids()
    _put(st2, vel2, cov2, [(9, 9), (9, 10)], dynamic=True, occ=0.9, v=(1.0, 2.0),
         c=(1.0, 1.0, 5.0))  # fmt: skip
    out2 = fuse_rigid_velocity(st2, vel2, cov2, valid2, cov_floor_mps2=FLOOR, bridge_cells=0)
    np.testing.assert_array_equal(out2, vel2)


def test_zero_covariances_give_the_mass_weighted_mean():
    # every cell's S is the floor alone: the fusion is sum(w mu) / sum(w)
    st, vel, cov, valid = _grids()
    _put(st, vel, cov, [(3, 3)], dynamic=True, occ=0.9, v=(1.0, 0.0), c=(0, 0, 0))
    _put(st, vel, cov, [(3, 4)], dynamic=True, occ=0.6, v=(4.0, -2.0), c=(0, 0, 0))
    out = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=0)
    want = (0.9 * np.array([1.0, 0.0]) + 0.6 * np.array([4.0, -2.0])) / 1.5
    np.testing.assert_allclose(out[:, 3, 3], want, rtol=1e-6)
    np.testing.assert_allclose(out[:, 3, 4], want, rtol=1e-6)


def test_no_dynamic_cell_returns_a_copy():
    st, vel, cov, valid = _grids()
    vel[:] = 1.5
    out = fuse_rigid_velocity(st, vel, cov, valid, cov_floor_mps2=FLOOR, bridge_cells=1)
    np.testing.assert_array_equal(out, vel)
    assert out is not vel


def test_frame_from_filter_fuses_only_when_configured():
    outs = {}
    for fusion in ("none", "rigid"):
        cfg = FilterConfig(resolution_m=0.2, size_cells=100, num_persistent=40_000,
                           num_birth=4_000, velocity_fusion=fusion)  # fmt: skip
        pf = ParticleFilter(cfg)
        for k in range(12):
            t = 0.05 * k
            box = np.array([[-4.0 + 8.0 * t, 1.0, 0.0, 4.5, 2.0]])
            pf.place_grid(0.0, 0.0)
            z_occ, z_free = perfect_measurement(cfg.grid, (0.0, 0.0), box)
            pf.step(z_occ, z_free, int(round(t * 1e6)))
        outs[fusion] = frame_from_filter(pf, 0, "")
    raw, fused = outs["none"], outs["rigid"]
    np.testing.assert_array_equal(raw.states, fused.states)
    np.testing.assert_array_equal(raw.velocity_cov, fused.velocity_cov)
    labels, n = dynamic_regions(raw.states, raw.velocity_valid, 1)
    assert n >= 1
    inside = labels > 0
    np.testing.assert_array_equal(raw.velocity[:, ~inside], fused.velocity[:, ~inside])
    # one velocity per region, equal to fusing the raw frame by hand
    want = fuse_rigid_velocity(raw.states, raw.velocity, raw.velocity_cov, raw.velocity_valid,
                               cov_floor_mps2=0.01, bridge_cells=1)  # fmt: skip
    np.testing.assert_array_equal(fused.velocity, want)
    for lab in range(1, n + 1):
        vals = fused.velocity[:, labels == lab]
        assert np.ptp(vals, axis=1).max() == 0.0


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("velocity_fusion", "object", "velocity_fusion must be one of"),
        ("fusion_cov_floor_mps2", 0.0, "fusion_cov_floor_mps2"),
        ("fusion_cov_floor_mps2", 1e-5, "fusion_cov_floor_mps2"),
        ("fusion_bridge_cells", 1.5, "fusion_bridge_cells"),
        ("fusion_bridge_cells", True, "fusion_bridge_cells"),
        ("fusion_bridge_cells", -1, "fusion_bridge_cells"),
        ("fusion_bridge_cells", 17, "fusion_bridge_cells"),
    ],
)
def test_fusion_config_is_validated(field, value, match):
    with pytest.raises(ConfigError, match=match):
        FilterConfig(**{field: value})


@pytest.mark.parametrize("bridge", [0, 1, 2])
def test_regions_match_labelling_the_whole_grid(bridge):
    # the labelling runs in the dynamic cells' bounding box: the same partition as on the
    # whole grid, also for cells on the grid's border
    from scipy import ndimage

    rng = np.random.default_rng(bridge)
    st, _, _, valid = _grids()
    dyn = np.zeros((SIZE, SIZE), bool)
    dyn[12:26, 9:30] = rng.random((14, 21)) < 0.15  # sparse objects well inside
    dyn[15:18, 0] = True  # one touching the left border
    labels_box, _ = dynamic_regions(st, valid, bridge)  # nothing dynamic yet
    assert not labels_box.any()
    st[:, dyn] = 0.0
    st[2, dyn] = 1.0
    labels, n = dynamic_regions(st, valid, bridge)
    grown = (
        ndimage.binary_dilation(dyn, np.ones((3, 3), bool), iterations=bridge) if bridge else dyn
    )
    ref, n_ref = ndimage.label(grown, np.ones((3, 3), bool))
    ref = np.where(dyn, ref, 0)
    assert n == n_ref
    rows = np.flatnonzero(dyn.any(axis=1))
    assert rows[-1] - rows[0] + 1 < SIZE  # the labelling box is smaller than the grid
    pairs = set(zip(labels[dyn].tolist(), ref[dyn].tolist(), strict=True))
    assert len(pairs) == len({a for a, _ in pairs}) == len({b for _, b in pairs})
