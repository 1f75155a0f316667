"""Inverse sensor model: one LiDAR sweep -> Dempster-Shafer masses (m_occ, m_free) per cell.

Points go to the ego frame with the calibration (ego-vehicle and too-close returns dropped),
then to the world-aligned frame of the filter grid. A coarse ground grid (low percentile of z,
cleaned, filled, smoothed) separates ground from obstacles (``obstacle_min_height_m`` ..
``obstacle_max_height_m`` above the local ground); polar bins (azimuth x range) around the
sensor get occupied mass as a Gaussian around the nearest obstacle (and around every other
obstacle return of the bin, ``occupy_all_returns``), free mass before the nearest (or up to
the farthest ground return where no obstacle was seen), and stay unknown where nothing
returned. A precomputed lookup table maps grid cells to polar bins.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.filter import sensor_kernels as S
from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.filter.errors import FilterError

#: the LiDAR may sit this far from the grid centre (ego within a cell + the mount offset)
MAX_SENSOR_OFFSET_M = 4.0


def build_polar_lut(
    size_cells: int, resolution_m: float, pad_cells: int, az_bins: int, range_res_m: float, nr: int
) -> NDArray[np.int32]:
    """(S, S) int32, S = size + 2 * pad: flat polar bin (k * az_bins + a) of each LUT cell
    centre seen from the LUT's centre corner; -1 beyond nr range bins."""
    s = size_cells + 2 * pad_cells
    idx = (np.arange(s, dtype=np.float64) + 0.5) * resolution_m
    half = 0.5 * s * resolution_m
    x = (half - idx)[:, None]  # rows along -x
    y = (half - idx)[None, :]  # cols along -y
    r = np.sqrt(x * x + y * y)
    az = np.floor((np.arctan2(y, x) + math.pi) / (2 * math.pi / az_bins)).astype(np.int64) % az_bins
    k = np.floor(r / range_res_m).astype(np.int64)
    flat = np.where(k < nr, k * az_bins + az, -1)
    return flat.astype(np.int32)


class InverseSensorModel:
    """LiDAR sweep -> (H, W) float32 m_occ, m_free on the filter grid."""

    def __init__(self, config: FilterConfig) -> None:
        self.config = config
        sc = config.sensor
        res = config.resolution_m
        self.pad_cells = int(math.ceil(MAX_SENSOR_OFFSET_M / res))
        self.max_range_m = (math.sqrt(2.0) * 0.5 * config.size_cells + self.pad_cells) * res
        self.num_azimuth = sc.num_azimuth_bins
        self.num_range = int(math.ceil(self.max_range_m / sc.range_resolution_m))
        self.lut = build_polar_lut(
            config.size_cells,
            res,
            self.pad_cells,
            self.num_azimuth,
            sc.range_resolution_m,
            self.num_range,
        )
        self.lut_range = np.where(self.lut >= 0, self.lut // self.num_azimuth, -1).astype(np.int32)
        self.lut_az = np.where(self.lut >= 0, self.lut % self.num_azimuth, -1).astype(np.int32)
        self.ground_cells = int(math.ceil(2.0 * self.max_range_m / sc.ground_cell_m))
        self.r_obs = np.zeros(self.num_azimuth, np.float64)
        self.r_gnd = np.zeros(self.num_azimuth, np.float64)
        #: (NA, NR) float32 occupied mass of every obstacle return (empty: nearest only)
        self.occ_polar = np.zeros(
            (self.num_azimuth, self.num_range) if sc.occupy_all_returns else (0, 0), np.float32
        )
        self.ground = np.zeros((self.ground_cells, self.ground_cells), np.float64)
        half_w = 0.5 * sc.ego_width_m + sc.ego_margin_m
        half_l = 0.5 * sc.ego_length_m + sc.ego_margin_m
        self.ego_box = np.array(
            [sc.ego_center_x_m - half_l, sc.ego_center_x_m + half_l, -half_w, half_w], np.float64
        )

    def virtual_sensor(
        self, world_from_lidar: NDArray[np.float64], grid_center_xy_m: tuple[float, float]
    ) -> tuple[int, int]:
        """Lattice offset (cells, along world x, y) of the grid corner nearest the LiDAR."""
        res = self.config.resolution_m
        kx = int(round((world_from_lidar[0, 3] - grid_center_xy_m[0]) / res))
        ky = int(round((world_from_lidar[1, 3] - grid_center_xy_m[1]) / res))
        if max(abs(kx), abs(ky)) > self.pad_cells:
            raise FilterError(
                f"the LiDAR is {kx * res:.1f} m, {ky * res:.1f} m from the grid centre, more than "
                f"{MAX_SENSOR_OFFSET_M} m: the grid must be placed on the ego pose of this sweep"
            )
        return kx, ky

    def measure(
        self,
        points_lidar: NDArray[np.float32],
        world_from_ego: NDArray[np.float64],
        ego_from_lidar: NDArray[np.float64],
        grid_center_xy_m: tuple[float, float],
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Masses of one sweep.

        Args:
            points_lidar: (N, >=3) float32, LiDAR frame, metres.
            world_from_ego, ego_from_lidar: (4, 4) float64 transforms.
            grid_center_xy_m: world position of the filter grid centre.

        Returns:
            (m_occ, m_free), each (H, W) float32 in the filter grid layout.
        """
        cfg = self.config
        sc = cfg.sensor
        res = cfg.resolution_m
        pts = np.ascontiguousarray(points_lidar[:, :3], dtype=np.float32)
        world_from_lidar = world_from_ego @ ego_from_lidar
        kx, ky = self.virtual_sensor(world_from_lidar, grid_center_xy_m)
        rel_from_lidar = world_from_lidar[:3, :].copy()
        rel_from_lidar[0, 3] -= grid_center_xy_m[0] + kx * res
        rel_from_lidar[1, 3] -= grid_center_xy_m[1] + ky * res
        rel_from_lidar[2, 3] -= world_from_ego[2, 3]
        rel = np.empty((pts.shape[0], 3), np.float64)
        keep = np.empty(pts.shape[0], np.bool_)
        S.points_kernel(
            pts, np.ascontiguousarray(ego_from_lidar[:3, :]), rel_from_lidar, self.ego_box,
            sc.min_range_m, rel, keep,
        )  # fmt: skip
        S.ground_kernel(
            rel, keep, self.ground_cells, sc.ground_cell_m, sc.ground_percentile,
            sc.ground_min_points, sc.ground_max_step_m, sc.ground_reject_low, self.ground,
        )  # fmt: skip
        S.polar_extremes_kernel(
            rel, keep, self.ground, sc.ground_cell_m, sc.obstacle_min_height_m,
            sc.obstacle_max_height_m, sc.below_ground_m, 2 * math.pi / self.num_azimuth,
            sc.azimuth_fill_bins, self.r_obs, self.r_gnd, sc.range_resolution_m,
            sc.occupied_mass, sc.occupied_sigma_m, self.occ_polar,
        )  # fmt: skip
        size = cfg.size_cells
        z_occ = np.empty((size, size), np.float32)
        z_free = np.empty((size, size), np.float32)
        # the polar masses (polar_masses_kernel) evaluated straight into the grid cells
        S.polar_grid_kernel(
            self.lut_range, self.lut_az, kx + self.pad_cells, ky + self.pad_cells, self.r_obs,
            self.r_gnd, sc.range_resolution_m, sc.occupied_mass, sc.occupied_sigma_m,
            sc.free_mass, sc.mass_clip, self.occ_polar, z_occ, z_free,
        )  # fmt: skip
        return z_occ, z_free
