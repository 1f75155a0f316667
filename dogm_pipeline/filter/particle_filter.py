"""The particle DOGM filter state and its cycle (Nuss et al. 2018, ANCHORS.md).

The grid is world-aligned (yaw 0) and ego-centred: its centre sits at
``anchor + resolution_m * (kx, ky)`` with integer (kx, ky) = floor((ego - anchor) / res), so
it moves by whole cells and the sub-cell remainder is kept (never rounded away). Particles
are in metres relative to the current grid centre, velocities in the world frame.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TypeVar

import numba
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.filter import kernels as K
from dogm_pipeline.filter import refutation as R
from dogm_pipeline.filter.config import RATE_REFERENCE_S, FilterConfig
from dogm_pipeline.filter.errors import FilterError
from dogm_pipeline.filter.refutation import StaticRefuter
from dogm_pipeline.geometry import FlatPose

#: element type of a grid moved by shift_grid
_G = TypeVar("_G", bound=np.generic)

#: random streams (one key per stream and cycle)
STREAM_PREDICT = 1
STREAM_BIRTH_ALLOC = 2
STREAM_BIRTH = 3
STREAM_RESAMPLE_ALLOC = 4
STREAM_RESAMPLE = 5
STREAM_MANOEUVRE = 6

STAGES = (
    "sensor_model", "predict", "sort", "update", "birth", "refute", "moments", "resample",
)  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class GridAnchor:
    """World position of the grid's cell lattice: centre = origin + res * (kx, ky)."""

    origin_x_m: float
    origin_y_m: float
    resolution_m: float

    def cells_for(self, ego_x_m: float, ego_y_m: float) -> tuple[int, int]:
        """Integer lattice offset (kx, ky) of the grid centred on the ego (floor)."""
        kx = math.floor((ego_x_m - self.origin_x_m) / self.resolution_m)
        ky = math.floor((ego_y_m - self.origin_y_m) / self.resolution_m)
        return int(kx), int(ky)

    def center(self, kx: int, ky: int) -> tuple[float, float]:
        return (self.origin_x_m + kx * self.resolution_m, self.origin_y_m + ky * self.resolution_m)


@numba.njit(parallel=True, cache=True)
def _shift_grid_kernel(grid, dkx, dky, out):  # type: ignore[no-untyped-def]
    """out[r, c] = grid[r - dkx, c - dky], 0 outside; rows in parallel."""
    h, w = grid.shape
    c0 = min(w, max(0, dky))
    c1 = max(c0, min(w, w + dky))
    for r in numba.prange(h):
        ro = r - dkx
        if ro < 0 or ro >= h:
            for c in range(w):
                out[r, c] = 0
            continue
        for c in range(c0):
            out[r, c] = 0
        for c in range(c0, c1):
            out[r, c] = grid[ro, c - dky]
        for c in range(c1, w):
            out[r, c] = 0


def shift_grid(
    grid: NDArray[_G], dkx: int, dky: int, out: NDArray[_G] | None = None
) -> NDArray[_G]:
    """Move an (H, W) grid into a grid whose centre moved by (dkx, dky) cells along world
    (+x, +y): new[r, c] = old[r - dkx, c - dky]; cells entering the grid are 0. Exact.

    ``out``: an (H, W) array of the same dtype, not aliasing ``grid``, to write into (the
    filter reuses one a cycle: a new zeroed grid each time cost an allocation and its page
    faults). Every cell of ``out`` is written (a numba kernel, rows in parallel: half the
    time of numpy's slice copies in the filter's cycle)."""
    out = np.empty_like(grid) if out is None else out
    _shift_grid_kernel(grid, int(dkx), int(dky), out)
    return out


@dataclass(frozen=True, kw_only=True)
class CellMoments:
    """Per-cell output of the moments stage, flat (ncells,) arrays in the GridSpec layout."""

    #: (2, ncells) float32, world (vx, vy), m/s
    mean_world_mps: NDArray[np.float32]
    #: (3, ncells) float32 (var_x, var_y, cov_xy) world, (m/s)^2
    cov_world_mps2: NDArray[np.float32]
    #: (ncells,) int32 persistent particles per cell
    count: NDArray[np.int32]
    #: (ncells,) float32 dynamic share of the occupied mass
    pi_dyn: NDArray[np.float32]


class ParticleFilter:
    """State and cycle of the particle DOGM filter; all buffers allocated once."""

    def __init__(self, config: FilterConfig) -> None:
        self.config = config
        size = config.size_cells
        self.ncells = size * size
        cap = config.num_persistent
        # a cycle without persistent particles (the first one; or after everything left the
        # grid) draws the whole budget as new-born
        self._full_birth = nb = max(config.num_birth, config.num_persistent)
        f32 = np.float32
        self._p = [np.zeros(cap, f32) for _ in range(5)]  # x, y, vx, vy, w (cell order)
        self._cell = np.zeros(cap, np.int32)
        # packed accelerations (ax, ay) of the particles / of the sorted ones ("ca"; else
        # empty): two int16 fixed-point halves per uint32 (kernels.ACCEL_QUANTA)
        na = cap if config.motion_model == "ca" else 0
        self._a = np.zeros(na, np.uint32)
        self._sa = np.zeros(na, np.uint32)

        self._s = [np.zeros(cap, f32) for _ in range(5)]  # sorted scratch
        self._b = [np.zeros(nb, f32) for _ in range(5)]  # new-born
        self._nchunks = max(1, numba.get_num_threads())
        self._hist = np.zeros((self._nchunks, self.ncells), np.int32)
        self._nblocks = (self.ncells + K.SCAN_BLOCK - 1) // K.SCAN_BLOCK
        self._block_i = np.zeros(self._nblocks, np.int64)
        self._block_f = np.zeros(self._nblocks, np.float64)
        self.cell_start = np.zeros(self.ncells + 1, np.int32)
        self.born_start = np.zeros(self.ncells + 1, np.int32)
        self._out_start = np.zeros(self.ncells + 1, np.int32)
        self.m_occ = np.zeros(self.ncells, f32)
        self.m_free = np.zeros(self.ncells, f32)
        self.m_occ_pred = np.zeros(self.ncells, f32)
        self._empty_grid = np.zeros(0, f32)
        self._m_free_prev = np.zeros(self.ncells, f32)
        self._m_occ_prev = np.zeros(self.ncells, f32)
        self.rho_b = np.zeros(self.ncells, f32)
        self.rho_p = np.zeros(self.ncells, f32)
        self._res_mass = np.zeros(self.ncells, f32)
        self.ratio = np.zeros(self.ncells, np.float64)
        self._mean = np.zeros((2, self.ncells), f32)
        self._cov = np.zeros((3, self.ncells), f32)
        self._count = np.zeros(self.ncells, np.int32)
        self._pi = np.zeros(self.ncells, f32)
        self.normals = K.make_normal_table(config.seed)
        self.disk = K.make_disk_table(config.seed)
        self.n = 0
        self.cycle = 0
        self.anchor: GridAnchor | None = None
        self.kx = 0
        self.ky = 0
        self.last_timestamp_us: int | None = None
        self.timings_ms: dict[str, float] = {}
        self.moments: CellMoments | None = None
        self._pending_shift = (0, 0)
        self.refuter = StaticRefuter(config) if config.static_refutation else None

    # -- grid placement -------------------------------------------------------------------
    def grid_pose(self) -> FlatPose:
        """World pose of the current grid centre (yaw 0)."""
        if self.anchor is None:
            raise FilterError("grid_pose() before the first place_grid(): no ego pose seen yet")
        cx, cy = self.anchor.center(self.kx, self.ky)
        return FlatPose(x_m=cx, y_m=cy, yaw_rad=0.0)

    def place_grid(self, ego_x_m: float, ego_y_m: float) -> tuple[int, int]:
        """Centre the grid on the ego for the next cycle; returns the shift in cells."""
        if self.anchor is None:
            self.anchor = GridAnchor(
                origin_x_m=float(ego_x_m),
                origin_y_m=float(ego_y_m),
                resolution_m=self.config.resolution_m,
            )
        kx, ky = self.anchor.cells_for(ego_x_m, ego_y_m)
        d = (kx - self.kx, ky - self.ky)
        self._pending_shift = (self._pending_shift[0] + d[0], self._pending_shift[1] + d[1])
        self.kx, self.ky = kx, ky
        return d

    # -- the cycle ------------------------------------------------------------------------
    def step(
        self,
        z_occ: NDArray[np.float32],
        z_free: NDArray[np.float32],
        timestamp_us: int,
        *,
        compute_moments: bool = True,
    ) -> None:
        """One filter cycle with a measurement (H, W) float32 m_occ, m_free on the current grid."""
        cfg = self.config
        size = cfg.size_cells
        if z_occ.shape != (size, size) or z_free.shape != (size, size):
            raise FilterError(
                f"measurement grids must be ({size}, {size}), got {z_occ.shape} and {z_free.shape}"
            )
        if self.anchor is None:
            raise FilterError("step() before place_grid(): call place_grid(ego_x, ego_y) first")
        zo = np.ascontiguousarray(z_occ, dtype=np.float32).reshape(-1)
        zf = np.ascontiguousarray(z_free, dtype=np.float32).reshape(-1)
        if self.last_timestamp_us is None:
            dt = 0.0
        else:
            dt = (timestamp_us - self.last_timestamp_us) * 1e-6
            if dt <= 0.0:
                raise FilterError(
                    f"timestamps must increase: {timestamp_us} after {self.last_timestamp_us} us"
                )
        self.last_timestamp_us = int(timestamp_us)
        scale = dt / RATE_REFERENCE_S
        survival = cfg.survival_prob**scale
        alpha = cfg.free_discount**scale
        dkx, dky = self._pending_shift
        self._pending_shift = (0, 0)
        res = cfg.resolution_m
        half = 0.5 * size * res
        t: dict[str, float] = {}
        seed, cyc = cfg.seed, self.cycle

        # predict + histogram (also moves particles into the shifted grid)
        t0 = time.perf_counter()
        q = cfg.accel_noise_mps2**2 * RATE_REFERENCE_S  # m^2 / s^3
        vel_std = math.sqrt(q * dt)
        pos_corr = 0.5 * dt * vel_std
        pos_std = math.sqrt(q * dt**3 / 12.0)
        # last cycle's masses moved into this grid, into buffers reused every cycle
        m_free_prev = self._m_free_prev
        shift_grid(self.m_free.reshape(size, size), dkx, dky, m_free_prev.reshape(size, size))
        m_occ_prev = self._empty_grid
        if cfg.first_sight_birth:
            m_occ_prev = self._m_occ_prev
            shift_grid(self.m_occ.reshape(size, size), dkx, dky, m_occ_prev.reshape(size, size))
        x, y, vx, vy, w = self._p
        # constant acceleration: an Ornstein-Uhlenbeck step over dt, exact, whose std over
        # 0.1 s is accel_walk_mps2 (the same stationary spread at 20 Hz and at 2 Hz)
        tau = cfg.accel_tau_s
        accel_decay = math.exp(-dt / tau)
        accel_std = cfg.accel_walk_mps2 * math.sqrt(
            -math.expm1(-2.0 * dt / tau) / -math.expm1(-2.0 * RATE_REFERENCE_S / tau)
        )
        K.predict_kernel(
            x, y, vx, vy, self.n, dkx * res, dky * res, dt, vel_std, pos_corr,
            pos_std, cfg.max_speed_mps, cfg.static_particles, self.normals,
            K.stream_key(seed, cyc, STREAM_PREDICT), half, 1.0 / res, size, self._cell, self._hist,
            self._a, accel_decay, accel_std, cfg.max_accel_mps2,
        )  # fmt: skip
        t1 = time.perf_counter()
        t["predict"] = t1 - t0

        # counting sort into cell order
        K.sort_offsets_kernel(self._hist, self.cell_start, self._block_i)
        sx, sy, svx, svy, sw = self._s
        K.scatter_kernel(
            x, y, vx, vy, w, self._cell, self.n, survival, self._hist, sx, sy, svx, svy, sw,
            self._a, self._sa,
        )  # fmt: skip
        t2 = time.perf_counter()
        t["sort"] = t2 - t1

        # occupancy prediction, Dempster update, birth/persistent split (every cell); the
        # velocity moments of the persistent particles in the same pass when asked for
        K.update_kernel(
            self.cell_start, sw, m_free_prev, zo, zf, alpha, survival, cfg.birth_prob,
            cfg.birth_min_occ, m_occ_prev, cfg.first_sight_known_mass,
            self.m_occ, self.m_free, self.m_occ_pred, self.rho_b, self.rho_p, self.ratio,
            compute_moments, svx, svy, cfg.dynamic_speed_mps, cfg.dynamic_mahalanobis_sq,
            cfg.velocity_cov_floor_mps2, self._mean, self._cov, self._count, self._pi,
        )  # fmt: skip
        t3 = time.perf_counter()
        t["update"] = t3 - t2

        # births: exact total, systematic allocation over rho_b
        u0 = float(K.counter_uniform_scalar(K.stream_key(seed, cyc, STREAM_BIRTH_ALLOC)))
        # no persistent particle after the sort: the whole budget is drawn as new-born
        no_persistent = int(self.cell_start[-1]) == 0
        n_birth = self._full_birth if no_persistent else cfg.num_birth
        K.allocate_kernel(self.rho_b, n_birth, u0, self.born_start, self._block_f)
        bx, by, bvx, bvy, bw = self._b
        K.birth_kernel(
            self.rho_b, self.born_start, self.normals, self.disk, K.stream_key(seed, cyc, STREAM_BIRTH),
            half, res, size, cfg.birth_narrow_weight, cfg.birth_narrow_std_mps,
            cfg.birth_broad_std_mps, cfg.birth_broad_uniform, cfg.max_speed_mps,
            m_free_prev, alpha, cfg.static_birth_free_gate, bx, by, bvx, bvy, bw,
        )  # fmt: skip
        t4 = time.perf_counter()
        t["birth"] = t4 - t3

        # object-level refutation of the static hypotheses of regions that moved
        # (the refuter when it found regions that moved, else None)
        refuted = self.refuter
        if refuted is not None and not refuted.find(
            zo, m_free_prev, timestamp_us, self.kx, self.ky
        ):
            refuted = None
        if refuted is not None:
            R.refute_static_kernel(
                refuted.cells, self.cell_start, svx, svy, sw, self.rho_p, self.born_start,
                bvx, bvy, bw, self.rho_b, cfg.dynamic_speed_mps, refuted.cell_vx,
                refuted.cell_vy, refuted.gate_mps,
            )  # fmt: skip
        t4r = time.perf_counter()
        t["refute"] = t4r - t4
        t4 = t4r

        # the moments of the cells whose weights the refutation changed, again
        self.moments = None
        if compute_moments:
            if refuted is not None:
                K.moments_cells_kernel(
                    refuted.cells, self.cell_start, svx, svy, sw, self.ratio,
                    cfg.dynamic_speed_mps, cfg.dynamic_mahalanobis_sq,
                    cfg.velocity_cov_floor_mps2, self._mean, self._cov, self._pi,
                )  # fmt: skip
            self.moments = self._cell_moments()
        t5 = time.perf_counter()
        t["moments"] = t5 - t4

        # order-preserving resampling; weight = cell mass / particles in the cell
        K.resample_mass_kernel(
            self.cell_start, self.born_start, self.m_occ, self.rho_p, self._res_mass
        )
        u1 = float(K.counter_uniform_scalar(K.stream_key(seed, cyc, STREAM_RESAMPLE_ALLOC)))
        K.allocate_kernel(self._res_mass, cfg.num_persistent, u1, self._out_start, self._block_f)
        K.resample_kernel(
            self.cell_start, sx, sy, svx, svy, sw, self.ratio, self.born_start,
            bx, by, bvx, bvy, bw,
            self.m_occ, self._out_start, K.stream_key(seed, cyc, STREAM_RESAMPLE),
            x, y, vx, vy, w, self._sa, self._a,
        )  # fmt: skip
        self.n = int(self._out_start[-1])
        t6 = time.perf_counter()
        t["resample"] = t6 - t5

        # the manoeuvre noise of the particles of moved regions (timed with the refutation)
        extra = cfg.manoeuvre_accel_noise_mps2**2 - cfg.accel_noise_mps2**2
        if self.refuter is not None and self.refuter.moved and extra > 0.0 and dt > 0.0:
            R.manoeuvre_noise_kernel(
                self.refuter.cells, self._out_start, vx, vy, self.normals,
                K.stream_key(seed, cyc, STREAM_MANOEUVRE),
                min(math.sqrt(extra * RATE_REFERENCE_S * dt), cfg.manoeuvre_max_spread_m / dt),
                cfg.max_speed_mps,
            )  # fmt: skip
        t["refute"] += time.perf_counter() - t6
        self.timings_ms = {k: v * 1e3 for k, v in t.items()}
        self.cycle += 1

    def compute_moments(self) -> CellMoments:
        """Velocity moments of the persistent particles of the last update."""
        cfg = self.config
        K.moments_kernel(
            self.cell_start, self._s[2], self._s[3], self._s[4], self.ratio, cfg.dynamic_speed_mps,
            cfg.dynamic_mahalanobis_sq, cfg.velocity_cov_floor_mps2,
            self._mean, self._cov, self._count, self._pi,
        )  # fmt: skip
        self.moments = self._cell_moments()
        return self.moments

    def _cell_moments(self) -> CellMoments:
        return CellMoments(
            mean_world_mps=self._mean, cov_world_mps2=self._cov, count=self._count, pi_dyn=self._pi
        )

    # -- views for tests and output -------------------------------------------------------
    def particles(self) -> tuple[NDArray[np.float32], ...]:
        """(x, y, vx, vy, w) views of the resampled particles (cell order)."""
        return tuple(a[: self.n] for a in self._p)

    def accelerations(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """(ax, ay) (n,) float32 copies of the resampled particles' accelerations, m/s^2
        (motion model "ca"; empty arrays with "cv"), unpacked from their uint32 storage."""
        n = self.n if self.config.motion_model == "ca" else 0
        return K.unpack_accel(self._a[:n], self.config.max_accel_mps2)

    def persistent(self) -> tuple[NDArray[np.float32], ...]:
        """(x, y, vx, vy, w) of the sorted, updated persistent particles of the last cycle
        (w with the update's per-cell factor applied: each cell's weights sum to rho_p)."""
        n = int(self.cell_start[-1])
        x, y, vx, vy, w = (a[:n] for a in self._s)
        cells = np.repeat(np.arange(self.ncells), np.diff(self.cell_start))
        return x, y, vx, vy, (w.astype(np.float64) * self.ratio[cells]).astype(np.float32)

    def born(self) -> tuple[NDArray[np.float32], ...]:
        """(x, y, vx, vy, w) of the new-born particles of the last cycle."""
        n = int(self.born_start[-1])
        return tuple(a[:n] for a in self._b)

    def set_particles(self, x, y, vx, vy, w) -> None:  # type: ignore[no-untyped-def]
        """Replace the particle set (tests). Arrays are (n,) float32 in metres / m/s."""
        n = len(x)
        if n > self.config.num_persistent:
            raise FilterError(f"{n} particles exceed num_persistent={self.config.num_persistent}")
        for dst, src in zip(self._p, (x, y, vx, vy, w), strict=True):
            dst[:n] = src
        if self._a.shape[0]:
            self._a[:n] = 0
        self.n = n
