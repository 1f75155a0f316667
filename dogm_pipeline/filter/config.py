"""Configuration of the inverse sensor model and the particle DOGM filter.

Rates follow the MATLAB ``trackerGridRFS`` convention (ANCHORS.md): the survival probability
and the free-space discount are given per ``RATE_REFERENCE_S`` (0.1 s) and raised to
``dt / 0.1`` for a cycle of ``dt`` seconds, so the same config runs on 20 Hz sweeps and on
2 Hz keyframes.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.geometry import GridSpec

#: Time base of the per-step rates (survival, free discount, process noise), seconds.
RATE_REFERENCE_S = 0.1
#: particle motion models (FilterConfig.motion_model)
MOTION_MODELS = ("cv", "ca")
#: output velocity fusions (FilterConfig.velocity_fusion)
VELOCITY_FUSIONS = ("none", "rigid")


def _check_range(name: str, value: float, lo: float, hi: float, *, open_lo: bool = False) -> None:
    ok = (value > lo if open_lo else value >= lo) and value <= hi
    if not (ok and math.isfinite(value)):
        bracket = "(" if open_lo else "["
        raise ConfigError(f"{name} must be in {bracket}{lo}, {hi}], got {value}")


@dataclass(frozen=True, kw_only=True)
class SensorModelConfig:
    """Inverse sensor model: LiDAR points -> Dempster-Shafer masses (m_occ, m_free) per cell."""

    #: polar bin sizes
    azimuth_resolution_deg: float = 0.25
    range_resolution_m: float = 0.1
    #: empty azimuth bins borrow the nearest returns of up to this many neighbours on each
    #: side (the HDL-32E fires every ~0.33 deg at 20 Hz, coarser than the 0.25 deg bins)
    azimuth_fill_bins: int = 1
    #: occupied mass at the nearest obstacle return, spread by a Gaussian in range
    occupied_mass: float = 0.95
    occupied_sigma_m: float = 0.12
    #: every obstacle return of an azimuth bin adds its Gaussian of occupied mass, not only
    #: the nearest (free space still ends at the nearest): the 32 beams see over and past
    #: low or thin obstacles (pedestrians, bicycles, bollards, low walls), which would
    #: otherwise hide what stands behind them in the whole bin. Off by default: the
    #: returns behind the nearest are never tested by free space, come and go with the beam
    #: geometry from scan to scan, and on the synthetic worlds at 20 Hz they turn parked
    #: cars and static structure dynamic (docs/filter.md, "Real LiDAR (issue 18)")
    occupy_all_returns: bool = False
    #: free mass between the sensor and the first obstacle / the farthest ground return
    free_mass: float = 0.8
    #: observed masses are clipped to [mass_clip, 1 - mass_clip]
    mass_clip: float = 1e-4
    #: coarse ground grid: cell size, the low percentile of z taken as ground, and the
    #: fewest points a coarse cell needs to estimate its own ground
    ground_cell_m: float = 2.0
    ground_percentile: float = 10.0
    ground_min_points: int = 3
    #: a coarse cell whose ground is more than this above its neighbourhood's lowest
    #: ground (plus ``ground_slope`` per metre) is replaced by the neighbourhood estimate
    ground_max_step_m: float = 0.4
    #: a coarse cell more than ``ground_max_step_m`` below the median ground of its 3x3
    #: neighbourhood takes that median first: real sweeps hold returns metres below the
    #: ground (reflections off wet road, glass and car bodies), and one such cell would
    #: become the "lowest" ground of its neighbours above, which turns their ground rings
    #: into obstacles that move with the ego (docs/filter.md)
    ground_reject_low: bool = True
    #: obstacles are points this far above the local ground; below ``-below_ground_m``
    #: points are dropped as noise / reflections
    obstacle_min_height_m: float = 0.25
    obstacle_max_height_m: float = 3.0
    below_ground_m: float = 0.5
    #: the ego vehicle's footprint in the ego frame (origin at the rear axle, x forward):
    #: returns inside it (plus margin) are dropped. nuScenes' Renault Zoe: ~4.1 m x 1.9 m.
    ego_length_m: float = 4.1
    ego_width_m: float = 1.9
    ego_center_x_m: float = 1.4
    ego_margin_m: float = 0.2
    #: returns closer than this to the sensor (horizontal) are dropped
    min_range_m: float = 1.0

    def __post_init__(self) -> None:
        _check_range("azimuth_resolution_deg", self.azimuth_resolution_deg, 0.0, 10.0, open_lo=True)
        _check_range("range_resolution_m", self.range_resolution_m, 0.0, 2.0, open_lo=True)
        if self.azimuth_fill_bins < 0:
            raise ConfigError(f"azimuth_fill_bins must be >= 0, got {self.azimuth_fill_bins}")
        _check_range("occupied_mass", self.occupied_mass, 0.0, 1.0, open_lo=True)
        _check_range("occupied_sigma_m", self.occupied_sigma_m, 0.0, 5.0, open_lo=True)
        _check_range("free_mass", self.free_mass, 0.0, 1.0)
        _check_range("mass_clip", self.mass_clip, 0.0, 0.1)
        _check_range("ground_cell_m", self.ground_cell_m, 0.0, 50.0, open_lo=True)
        _check_range("ground_percentile", self.ground_percentile, 0.0, 100.0)
        if self.ground_min_points < 1:
            raise ConfigError(f"ground_min_points must be >= 1, got {self.ground_min_points}")
        _check_range("ground_max_step_m", self.ground_max_step_m, 0.0, 10.0, open_lo=True)
        if not 0.0 <= self.obstacle_min_height_m < self.obstacle_max_height_m:
            raise ConfigError(
                "need 0 <= obstacle_min_height_m < obstacle_max_height_m, got "
                f"{self.obstacle_min_height_m} and {self.obstacle_max_height_m}"
            )
        _check_range("below_ground_m", self.below_ground_m, 0.0, 10.0)
        _check_range("ego_length_m", self.ego_length_m, 0.0, 30.0)
        _check_range("ego_width_m", self.ego_width_m, 0.0, 10.0)
        _check_range("ego_margin_m", self.ego_margin_m, 0.0, 5.0)
        _check_range("min_range_m", self.min_range_m, 0.0, 20.0)

    @property
    def num_azimuth_bins(self) -> int:
        return int(round(360.0 / self.azimuth_resolution_deg))


@dataclass(frozen=True, kw_only=True)
class FilterConfig:
    """The particle DOGM filter (Nuss et al. 2018) with its documented defaults.

    Grid: world-aligned, ego-centred, ``size_cells`` x ``size_cells`` cells of
    ``resolution_m`` (default 80 m x 80 m at 0.1 m). Particles live in metres relative to the
    grid centre with world velocities.
    """

    resolution_m: float = 0.1
    size_cells: int = 800
    #: particles kept after resampling / new-born particles drawn per cycle
    num_persistent: int = 2_000_000
    num_birth: int = 200_000
    #: survival probability p_S and free-space discount alpha per 0.1 s
    survival_prob: float = 0.99
    free_discount: float = 0.9
    #: birth probability p_B of the persistent/new-born split, per cycle (not scaled with
    #: dt: per 0.1 s it would be 0.096 at 2 Hz keyframes, which cuts the dynamic detection
    #: at keyframe rate; docs/filter.md)
    birth_prob: float = 0.02
    #: no new-born mass in cells whose posterior occupied mass is below this: the clipped
    #: masses of free and unobserved cells (~1e-4) would otherwise draw most of the births
    birth_min_occ: float = 0.1
    #: in cells seen for the first time the birth probability rises to 1: p_B + (1 - p_B) *
    #: u, u = clip(1 - (m_occ_prev + m_free_prev + m_occ_pred) / first_sight_known_mass,
    #: 0, 1) with the previous cycle's posterior masses and this cycle's predicted one (a
    #: cell known or predicted at least that much keeps p_B). Particles that drift into
    #: space nobody has seen meet no test; when that space comes into view occupied, the
    #: plain split (p_B = 0.02) hands most of its mass to the few that landed there. Where
    #: the grid knew and predicted (next to) nothing they keep m_O times what they
    #: predicted; the cells a tracked object moves into keep its particles' mass
    #: (docs/filter.md)
    first_sight_birth: bool = True
    first_sight_known_mass: float = 0.2
    #: white-acceleration process noise: spectral density q = accel_noise_mps2**2 * 0.1 s,
    #: i.e. a velocity random walk of accel_noise_mps2 * 0.1 m/s per 0.1 s (at any rate)
    accel_noise_mps2: float = 2.0
    #: particle speeds are clamped to this
    max_speed_mps: float = 25.0
    #: particle motion: "cv" (constant velocity, the paper's) or "ca" (constant
    #: acceleration: each particle also carries (ax, ay), an Ornstein-Uhlenbeck process
    #: with time constant accel_tau_s whose step over 0.1 s has std accel_walk_mps2 (exact
    #: discretisation: the same stationary spread at any rate), |a| <= max_accel_mps2;
    #: new-borns start at a = 0; stored as int16 fixed point, two per uint32). On 20 Hz
    #: sweeps "ca" follows speed changes better; on 2 Hz keyframes it detects fewer movers;
    #: it costs one more 4-byte particle array every cycle (docs/filter.md)
    motion_model: str = "cv"
    accel_tau_s: float = 2.0
    accel_walk_mps2: float = 0.3
    max_accel_mps2: float = 4.0
    #: particles with exactly zero velocity (the narrow birth component when
    #: birth_narrow_std_mps is 0) get no process noise: a static hypothesis stays static
    #: instead of random-walking (which leaves static cells with a non-zero mean speed)
    static_particles: bool = True
    #: birth velocity prior (world frame): a mixture of a narrow static-like zero-mean
    #: Gaussian (weight, std; std 0: exactly static particles, see static_particles) and a
    #: broad component: uniform in the disk of radius birth_broad_std_mps
    #: (birth_broad_uniform) or a zero-mean Gaussian of that std
    birth_narrow_weight: float = 0.11
    birth_narrow_std_mps: float = 0.0
    birth_broad_std_mps: float = 20.0
    birth_broad_uniform: bool = True
    #: the narrow component's weight in a cell is scaled by 1 - the cell's discounted
    #: previous free mass (alpha * m_free): occupancy appearing where the grid believed
    #: free space was brought by motion
    #: (the DS conflict m_free,pred x m_occ,z), so the front of a moving object gets no
    #: static hypotheses, while cells seen for the first time (unknown) still do
    static_birth_free_gate: bool = True
    #: a cell's dynamic share pi_dyn is the persistent weight faster than dynamic_speed_mps,
    #: counted only when the mean velocity passes mu^T Sigma^-1 mu >= dynamic_mahalanobis_sq
    dynamic_speed_mps: float = 0.5
    dynamic_mahalanobis_sq: float = 4.0
    #: added to the velocity covariance diagonal in the Mahalanobis gate, (m/s)^2
    velocity_cov_floor_mps2: float = 0.01
    #: P_D counts only the mass with evidence of motion: rho_p * pi_dyn (the persistent
    #: particles, which the measurements have tested; the new-born mass, velocities drawn
    #: from the prior, counts as static), and all of m_occ in the regions the refutation
    #: found moving (False: P_D = m_occ * pi_dyn). Where occupancy appears (a cell seen for
    #: the first time, or one measured free before) the few particles predicted into it
    #: hold a small share of its mass, and they are moving ones from elsewhere
    #: (docs/filter.md)
    persistent_dynamic: bool = True
    #: output velocity: "none" (each cell its particles' mean) or "rigid" (each 8-connected
    #: region of dynamic cells gets the information-weighted mean of its cells, the
    #: covariances floored by fusion_cov_floor_mps2 (>= 1e-4) on the diagonal; regions
    #: bridge gaps of up to 2 * fusion_bridge_cells cells, 0.2 m at the default 0.1 m cells;
    #: filter/fusion.py). A face of an object only
    #: observes the velocity across it (the aperture problem); the fusion combines the
    #: faces. The particles are unchanged; velocity_cov stays the cells' particle spread
    velocity_fusion: str = "rigid"
    fusion_cov_floor_mps2: float = 0.01
    fusion_bridge_cells: int = 1
    #: object-level refutation of static hypotheses (filter/refutation.py). Each cycle the
    #: occupied measurement cells (>= refutation_occupied_mass) are OR-pooled onto
    #: refutation_cell_m cells; each 8-connected region of refutation_min_cells to
    #: refutation_max_cells coarse cells, with >= refutation_min_entered_cells fine cells
    #: measured occupied where the grid's free mass was >= refutation_free_mass, is matched
    #: against the newest measurement at least refutation_baseline_s old (at most
    #: refutation_max_age_s) over shifts up to refutation_max_speed_mps x age (at most
    #: refutation_max_shift_cells; 50 cells reach 20 m/s at 2 Hz, and radii above 8 cells
    #: are searched in two levels, so the search costs about the same at any rate). It
    #: moved when its best shift implies >= refutation_min_speed_mps and lowers the zero
    #: shift's mismatch by >= refutation_min_gain_cells coarse cells and to <=
    #: refutation_max_ratio of it; then its cells' particles slower than dynamic_speed_mps
    #: give their weight to the faster ones
    static_refutation: bool = True
    refutation_cell_m: float = 0.2
    refutation_occupied_mass: float = 0.5
    refutation_baseline_s: float = 0.05
    refutation_max_age_s: float = 1.0
    refutation_min_speed_mps: float = 1.0
    refutation_max_speed_mps: float = 20.0
    refutation_max_shift_cells: int = 50
    refutation_min_cells: int = 6
    refutation_max_cells: int = 4000
    refutation_min_gain_cells: int = 6
    refutation_max_ratio: float = 0.4
    refutation_free_mass: float = 0.5
    refutation_min_entered_cells: int = 16
    #: a region cell matches a reference cell (and back) within this many coarse cells (0
    #: or 1), where the slowest motion the test must see (refutation_min_speed_mps x age)
    #: moves a region by more than twice that (2 Hz keyframes, not 20 Hz sweeps): two
    #: scans half a second apart sample a thin face at different places, and with exact
    #: matching a face one cell wide overlaps its moved copy only where the sub-cell
    #: offsets agree, which leaves half of a moving bus unmatched at its true shift. With
    #: the tolerance a small region also matches clutter by chance, so its best shift must
    #: lower the mismatch by refutation_min_gain_fraction of its cells: a parked car's zero
    #: shift misses only a few of them, a moved object's most, and still about half when
    #: it moves along a long visible side, which slides along itself (docs/filter.md)
    refutation_tolerance_cells: int = 1
    #: where the tolerance applies, the regions up to 2 * refutation_bridge_cells coarse
    #: cells apart are also matched as one group (labelled after a dilation by that many
    #: cells), and a region that did not move alone moves with its group when the group
    #: moved and the region's own best shift passes every test but the gain fraction. A
    #: vehicle's returns break where glass, dark paint or the beam spacing leave a gap; a
    #: piece shows a fraction of the motion, less than its share of the cells when it is a
    #: side sliding along itself (scene-0916's bus at 2 Hz). A parked car keeps its own
    #: best shift, zero, and stays (docs/filter.md). 0: off
    refutation_bridge_cells: int = 1
    refutation_min_gain_fraction: float = 0.4
    #: where the tolerance applies (2 Hz keyframes): a region that moved left the place it
    #: came from, so the mismatch of a shift other than zero also counts, times this
    #: weight, the reference cells of the shifted box still occupied now outside the
    #: region's own place (0: off). With the tolerance and a 50-cell search a small region
    #: matches clutter by chance almost anywhere, and static structure seen from a new
    #: place matches its own neighbours; what it matched is still there, while a mover's
    #: old place is empty or hidden. On scene-0916 at 2 Hz the regions found moving that
    #: way held 89 % of the static cells called dynamic (docs/filter.md)
    refutation_source_weight: float = 1.0
    #: in moved regions also the particles far from the region's velocity (its best shift /
    #: age) give their weight away, not only the slow ones: the gate is the shift's
    #: resolution, (tolerance + 1) cells / age, plus max_accel_mps2 x age / 2. At 2 Hz the
    #: shift measures a moving object's velocity to 0.8 m/s, while its particles, drawn from
    #: the broad birth prior and tested by one thin face every 0.5 s, take seconds to find
    #: it (the aperture problem; docs/filter.md). A region whose best shift is ambiguous
    #: (a shift far from it matches nearly as well: one long face sliding along itself,
    #: refutation.AMBIGUITY_FRACTION) gets no gate, only the speed test. The gate applies
    #: only where the shift's resolution, (tolerance + 1) cells / age, is at most
    #: refutation_min_speed_mps (2 Hz keyframes): between 20 Hz sweeps one cell is 4 m/s,
    #: and a static region's spurious one-cell shift would hand its weight to particles
    #: at that speed (docs/filter.md)
    refutation_velocity_gate: bool = True
    #: white-acceleration process noise of the particles in regions the refutation found
    #: moving (accel_noise_mps2 elsewhere): after resampling, their non-static particles
    #: get the extra velocity noise of the difference of the spectral densities. Objects
    #: that move are the ones that speed up, brake and turn; a high noise everywhere would
    #: also shake static cells (docs/filter.md). No effect when it is <= accel_noise_mps2
    #: or without static_refutation
    manoeuvre_accel_noise_mps2: float = 10.0
    #: the manoeuvre noise's velocity std per cycle is capped at this / dt: over one cycle
    #: it may spread the particles by about the width of a face's occupied band
    #: (occupied_sigma_m), no more. At 20 Hz the cap (3 m/s) is far above the noise
    #: (0.7 m/s); at 2 Hz keyframes the white noise (2.2 m/s, 1.1 m over 0.5 s) would
    #: throw most particles of a moving object off its faces at the next measurement
    manoeuvre_max_spread_m: float = 0.15
    #: seed of the counter-based random numbers
    seed: int = 0
    sensor: SensorModelConfig = field(default_factory=SensorModelConfig)

    def __post_init__(self) -> None:
        _check_range("resolution_m", self.resolution_m, 0.0, 10.0, open_lo=True)
        if not 8 <= self.size_cells <= 8192 or self.size_cells % 2:
            raise ConfigError(f"size_cells must be even and in [8, 8192], got {self.size_cells}")
        if not 1 <= self.num_persistent <= 2**30:
            raise ConfigError(f"num_persistent must be in [1, 2**30], got {self.num_persistent}")
        if not 1 <= self.num_birth <= 2**28:
            raise ConfigError(f"num_birth must be in [1, 2**28], got {self.num_birth}")
        _check_range("survival_prob", self.survival_prob, 0.0, 1.0, open_lo=True)
        if self.survival_prob >= 1.0:
            raise ConfigError(f"survival_prob must be < 1, got {self.survival_prob}")
        _check_range("free_discount", self.free_discount, 0.0, 1.0)
        _check_range("birth_prob", self.birth_prob, 0.0, 1.0, open_lo=True)
        _check_range("birth_min_occ", self.birth_min_occ, 0.0, 1.0)
        _check_range("first_sight_known_mass", self.first_sight_known_mass, 0.0, 1.0, open_lo=True)
        _check_range("accel_noise_mps2", self.accel_noise_mps2, 0.0, 100.0)
        _check_range("max_speed_mps", self.max_speed_mps, 0.0, 200.0, open_lo=True)
        if self.motion_model not in MOTION_MODELS:
            raise ConfigError(
                f"motion_model must be one of {MOTION_MODELS}, got {self.motion_model!r}"
            )
        _check_range("accel_tau_s", self.accel_tau_s, 0.0, 1000.0, open_lo=True)
        _check_range("accel_walk_mps2", self.accel_walk_mps2, 0.0, 100.0)
        # >= 1e-3: the stored int16 steps are max_accel / 32767, and a tinier limit would
        # underflow the float32 norm clamp before the packing
        _check_range("max_accel_mps2", self.max_accel_mps2, 1e-3, 100.0)
        _check_range("birth_narrow_weight", self.birth_narrow_weight, 0.0, 1.0)
        _check_range("birth_narrow_std_mps", self.birth_narrow_std_mps, 0.0, 100.0)
        _check_range("birth_broad_std_mps", self.birth_broad_std_mps, 0.0, 100.0)
        _check_range("dynamic_speed_mps", self.dynamic_speed_mps, 0.0, 100.0)
        _check_range("dynamic_mahalanobis_sq", self.dynamic_mahalanobis_sq, 0.0, 1e6)
        _check_range("velocity_cov_floor_mps2", self.velocity_cov_floor_mps2, 0.0, 100.0)
        if self.velocity_fusion not in VELOCITY_FUSIONS:
            raise ConfigError(
                f"velocity_fusion must be one of {VELOCITY_FUSIONS}, got {self.velocity_fusion!r}"
            )
        _check_range("fusion_cov_floor_mps2", self.fusion_cov_floor_mps2, 1e-4, 100.0)
        if (
            not isinstance(self.fusion_bridge_cells, int)
            or isinstance(self.fusion_bridge_cells, bool)
            or not 0 <= self.fusion_bridge_cells <= 16
        ):
            raise ConfigError(
                f"fusion_bridge_cells must be in [0, 16], got {self.fusion_bridge_cells}"
            )
        _check_range("refutation_cell_m", self.refutation_cell_m, 0.0, 10.0, open_lo=True)
        _check_range(
            "refutation_occupied_mass", self.refutation_occupied_mass, 0.0, 1.0, open_lo=True
        )
        _check_range("refutation_baseline_s", self.refutation_baseline_s, 0.0, 10.0)
        _check_range("refutation_max_age_s", self.refutation_max_age_s, 0.0, 60.0, open_lo=True)
        _check_range("refutation_min_speed_mps", self.refutation_min_speed_mps, 0.0, 100.0)
        _check_range(
            "refutation_max_speed_mps", self.refutation_max_speed_mps, 0.0, 200.0, open_lo=True
        )
        _check_range("refutation_max_ratio", self.refutation_max_ratio, 0.0, 1.0)
        _check_range("refutation_free_mass", self.refutation_free_mass, 0.0, 1.0)
        _check_range("refutation_min_gain_fraction", self.refutation_min_gain_fraction, 0.0, 10.0)
        _check_range("refutation_source_weight", self.refutation_source_weight, 0.0, 100.0)
        _check_range("manoeuvre_accel_noise_mps2", self.manoeuvre_accel_noise_mps2, 0.0, 100.0)
        _check_range("manoeuvre_max_spread_m", self.manoeuvre_max_spread_m, 0.0, 100.0)
        for name, lo, hi in (
            ("refutation_max_shift_cells", 1, 256),
            ("refutation_min_cells", 1, 2**30),
            ("refutation_max_cells", 1, 2**30),
            ("refutation_min_gain_cells", 1, 2**30),
            ("refutation_min_entered_cells", 0, 2**30),
            ("refutation_tolerance_cells", 0, 1),
            ("refutation_bridge_cells", 0, 4),
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
                raise ConfigError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
        if self.refutation_max_age_s < self.refutation_baseline_s:
            raise ConfigError(
                "need refutation_baseline_s <= refutation_max_age_s, got "
                f"{self.refutation_baseline_s} and {self.refutation_max_age_s}"
            )
        if self.refutation_min_cells > self.refutation_max_cells:
            raise ConfigError(
                "need refutation_min_cells <= refutation_max_cells, got "
                f"{self.refutation_min_cells} and {self.refutation_max_cells}"
            )
        if not 0 <= self.seed < 2**63:
            raise ConfigError(f"seed must be in [0, 2**63), got {self.seed}")
        if not isinstance(self.sensor, SensorModelConfig):
            raise ConfigError("sensor must be a SensorModelConfig")

    @property
    def grid(self) -> GridSpec:
        return GridSpec(size_cells=self.size_cells, resolution_m=self.resolution_m)

    @property
    def num_cells(self) -> int:
        return self.size_cells * self.size_cells

    @staticmethod
    def small(**overrides: Any) -> FilterConfig:
        """A fast preset for tests: 80 m at 0.2 m (400 x 400), 2e5 + 2e4 particles."""
        kwargs: dict[str, Any] = dict(
            resolution_m=0.2, size_cells=400, num_persistent=200_000, num_birth=20_000
        )
        kwargs.update(overrides)
        return FilterConfig(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (nested ``sensor``), the inverse of :meth:`from_dict`."""
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: dict[str, Any]) -> FilterConfig:
        """Build a config from :meth:`to_dict` output; unknown keys raise ConfigError."""
        known = {f.name for f in dataclasses.fields(FilterConfig)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(
                f"unknown FilterConfig keys {sorted(unknown)}; known: {sorted(known)}"
            )
        kwargs = dict(data)
        sensor = kwargs.pop("sensor", None)
        if sensor is not None:
            if isinstance(sensor, SensorModelConfig):
                kwargs["sensor"] = sensor
            else:
                sknown = {f.name for f in dataclasses.fields(SensorModelConfig)}
                sunknown = set(sensor) - sknown
                if sunknown:
                    raise ConfigError(f"unknown sensor keys {sorted(sunknown)}")
                kwargs["sensor"] = SensorModelConfig(**sensor)
        try:
            return FilterConfig(**kwargs)
        except TypeError as exc:  # a field of the wrong type, e.g. a string particle count
            raise ConfigError(f"bad FilterConfig: {exc}") from None

    @staticmethod
    def load(path: Path | None = None, *, small: bool = False) -> FilterConfig:
        """The defaults (or :meth:`small` with ``small``) updated with the fields of the JSON
        file ``path``; its ``sensor`` section updates the sensor fields one by one.

        Raises:
            ConfigError: the file is missing, not a JSON object, or holds a bad field.
        """
        base: dict[str, Any] = FilterConfig.small().to_dict() if small else {}
        if path is not None:
            if not Path(path).is_file():
                raise ConfigError(f"filter config {path} does not exist")
            try:
                data = json.loads(Path(path).read_text())
            except json.JSONDecodeError as exc:
                raise ConfigError(f"filter config {path} is not valid JSON: {exc}") from None
            if not isinstance(data, dict):
                raise ConfigError(
                    f"filter config {path} must hold a JSON object of FilterConfig fields"
                )
            sensor = {**base.get("sensor", {}), **data.pop("sensor", {})}
            base.update(data)
            if sensor:
                base["sensor"] = sensor
        return FilterConfig.from_dict(base)
