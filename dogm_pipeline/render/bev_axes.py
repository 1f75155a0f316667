"""Metric axes of a BEV grid image: extent, labels, the ego box and the forward arrow.

A grid image is drawn with ``imshow(origin="upper", extent=bev_extent(grid))``: row 0 at
the top, so forward (+x, rows decreasing) is up, and the ego's right (-y, columns
increasing) is to the right (CONVENTIONS.md §2). The horizontal axis is "right of the ego"
(= -y) and the vertical axis "forward" (= x), both in metres with the ego of the window's
frame at the origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import FancyArrow, Polygon

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.filter.config import SensorModelConfig
from dogm_pipeline.geometry import FlatPose, GridSpec
from dogm_pipeline.render.style import LABEL_PT, SMALL_PT, TITLE_PT

#: Colour of the ego box and the forward arrow: visible on black DOGMs and white composites.
EGO_COLOR = "#ffd400"


@dataclass(frozen=True, kw_only=True)
class EgoBox:
    """The ego vehicle's footprint in its own frame (origin at the rear axle, x forward).

    Attributes:
        length_m, width_m: box size.
        center_x_m: box centre ahead of the origin.
    """

    length_m: float
    width_m: float
    center_x_m: float

    def __post_init__(self) -> None:
        if not (self.length_m > 0 and self.width_m > 0):
            raise ConfigError(
                f"ego box must have a positive size, got {self.length_m} x {self.width_m} m"
            )

    @staticmethod
    def from_sensor_config(config: SensorModelConfig) -> EgoBox:
        """The footprint the filter cuts out of the LiDAR returns (its config)."""
        return EgoBox(
            length_m=config.ego_length_m,
            width_m=config.ego_width_m,
            center_x_m=config.ego_center_x_m,
        )

    def corners_xy_m(self, pose: FlatPose | None = None) -> np.ndarray:
        """(4, 2) float64 corners (x, y) in metres, in the frame ``pose`` is given in (the
        window's frame; None: the ego at the origin)."""
        hl, hw = 0.5 * self.length_m, 0.5 * self.width_m
        local = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]], dtype=np.float64) + np.array(
            [self.center_x_m, 0.0]
        )
        if pose is None:
            return local
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array([pose.x_m, pose.y_m])


def bev_extent(grid: GridSpec) -> tuple[float, float, float, float]:
    """``imshow`` extent (left, right, bottom, top) in metres: (right of ego, forward)."""
    half = 0.5 * grid.length_m
    return (-half, half, -half, half)


def xy_to_plot(xy_m: np.ndarray) -> np.ndarray:
    """(..., 2) window-frame (x, y) metres -> (..., 2) plot coordinates (right = -y, forward = x)."""
    xy = np.asarray(xy_m, dtype=np.float64)
    return np.stack([-xy[..., 1], xy[..., 0]], axis=-1)


def style_bev_axes(ax: Axes, grid: GridSpec, *, title: str, labels: bool = True) -> None:
    """Title, metre ticks and axis labels of a BEV panel."""
    left, right, bottom, top = bev_extent(grid)
    ax.set_xlim(left, right)
    ax.set_ylim(bottom, top)
    # five ticks per axis: readable metres, and far fewer labels to lay out than the default
    ax.set_xticks(np.linspace(left, right, 5))
    ax.set_yticks(np.linspace(bottom, top, 5))
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=TITLE_PT)
    ax.tick_params(labelsize=SMALL_PT, length=2)
    if labels:
        ax.set_xlabel("right of ego (m)", fontsize=LABEL_PT)
        ax.set_ylabel("forward (m)", fontsize=LABEL_PT)


def draw_ego(
    ax: Axes,
    ego: EgoBox,
    grid: GridSpec,
    *,
    pose: FlatPose | None = None,
    arrow: bool = True,
) -> None:
    """The ego box outline and, with ``arrow``, an arrow along its forward direction."""
    corners = xy_to_plot(ego.corners_xy_m(pose))
    ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor=EGO_COLOR, linewidth=0.8))
    if not arrow:
        return
    p = pose if pose is not None else FlatPose(x_m=0.0, y_m=0.0, yaw_rad=0.0)
    length = 0.12 * grid.length_m
    start = xy_to_plot(np.array([p.x_m, p.y_m]) + ego.center_x_m * _heading(p.yaw_rad))
    delta = xy_to_plot(length * _heading(p.yaw_rad))
    ax.add_patch(
        FancyArrow(
            float(start[0]),
            float(start[1]),
            float(delta[0]),
            float(delta[1]),
            width=0.004 * grid.length_m,
            head_width=0.03 * grid.length_m,
            head_length=0.03 * grid.length_m,
            length_includes_head=True,
            color=EGO_COLOR,
        )
    )


def _heading(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(yaw_rad), math.sin(yaw_rad)])
