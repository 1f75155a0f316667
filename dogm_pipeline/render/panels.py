"""Panels of BEV figures, each drawn onto a matplotlib ``Axes`` on the grid's metric axes.

Every grid panel is an ``imshow(origin="upper", extent=bev_extent(grid))`` of an RGB image
made by :mod:`dogm_pipeline.render.colors`, so forward is up and one cell covers its
``resolution_m`` square (see :mod:`dogm_pipeline.render.bev_axes`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Rectangle
from numpy.typing import NDArray

from data_schemas import v1
from dogm_pipeline.geometry import GridSpec
from dogm_pipeline.render.bev_axes import bev_extent, style_bev_axes
from dogm_pipeline.render.colors import (
    MOTION_FULL_SCALE_MPS,
    RGB_STATES,
    dogm_rgb,
    instance_color,
    instance_rgb,
    motion_rgb,
    time_colors,
    time_composite,
    wheel_legend,
)
from dogm_pipeline.render.style import LABEL_PT, SMALL_PT, TINY_PT

#: Seconds between two keyframes of a window (flows are per keyframe step).
STEP_S = v1.KEYFRAME_PERIOD_US * 1e-6
#: Colour of ground-truth outlines drawn over predictions.
TRUTH_OUTLINE_COLOR = "#00c8ff"


def show_grid(
    ax: Axes, rgb: NDArray[np.floating], grid: GridSpec, *, title: str, labels: bool = True
) -> None:
    """An (H, W, 3) image of the grid on its metric axes."""
    ax.imshow(rgb, origin="upper", extent=bev_extent(grid), interpolation="nearest")
    style_bev_axes(ax, grid, title=title, labels=labels)


def blank_panel(ax: Axes, grid: GridSpec, *, title: str, note: str, labels: bool = True) -> None:
    """A grey panel that says why it is empty (no input after t, no truth before t)."""
    show_grid(ax, np.full((2, 2, 3), 0.5), grid, title=title, labels=labels)
    ax.text(0.5, 0.5, note, transform=ax.transAxes, ha="center", va="center", fontsize=LABEL_PT)


def dogm_image(inputs: NDArray[np.floating]) -> NDArray[np.floating]:
    """(H, W, 3) paper-coloured DOGM of one keyframe's (C, H, W) inputs (``v1.INPUT_CHANNELS``)."""
    unknown, dynamic, static = (inputs[v1.INPUT_CHANNELS.index(n)] for n in RGB_STATES)
    return dogm_rgb(unknown, dynamic, static)


def velocity_image(inputs: NDArray[np.floating]) -> NDArray[np.float64]:
    """(H, W, 3) motion-wheel image of one keyframe's DOGM velocity, bright where occupied."""
    ch = v1.INPUT_CHANNELS
    occupied = inputs[ch.index("dynamic")] + inputs[ch.index("static")]
    return motion_rgb(
        inputs[ch.index("velocity_u")],
        inputs[ch.index("velocity_v")],
        full_scale=MOTION_FULL_SCALE_MPS,
        weight=occupied,
    )


def flow_motion_image(
    flow_cells: NDArray[np.floating],
    weight: NDArray[np.floating],
    resolution_m: float,
) -> NDArray[np.float64]:
    """(H, W, 3) motion-wheel image of a backward flow (2, H, W), cells per keyframe step.

    The backward flow points from where a thing is back to where it was; the wheel shows
    the motion, its negative, in m/s, so a car driving forward has the colour of forward
    in the legend (and of its DOGM velocity).
    """
    to_mps = -resolution_m / STEP_S
    return motion_rgb(
        flow_cells[0] * to_mps,
        flow_cells[1] * to_mps,
        full_scale=MOTION_FULL_SCALE_MPS,
        weight=weight,
    )


def draw_time_composite(
    ax: Axes,
    grids: NDArray[np.floating],
    grid: GridSpec,
    *,
    title: str,
    labels: bool = True,
    outline: NDArray[np.floating] | None = None,
) -> None:
    """(T, H, W) grids of consecutive keyframes (starting at t) in the time colours, on white.

    Args:
        outline: optional (H, W) coverage whose 0.5 contour is drawn over the image (e.g. the
            ground truth of the last step over a prediction).
    """
    show_grid(
        ax, time_composite(grids, time_colors(grids.shape[0])), grid, title=title, labels=labels
    )
    if outline is not None and np.any(outline >= v1.POSITIVE_COVERAGE):
        ax.contour(
            np.asarray(outline, dtype=np.float64),
            levels=[v1.POSITIVE_COVERAGE],
            colors=TRUTH_OUTLINE_COLOR,
            linewidths=0.6,
            origin="upper",
            extent=bev_extent(grid),
        )


def draw_instances(
    ax: Axes, instance: NDArray[np.integer], grid: GridSpec, *, title: str, labels: bool = True
) -> None:
    """Instance ids in qualitative colours, each id written at its footprint's centre."""
    show_grid(ax, instance_rgb(instance), grid, title=title, labels=labels)
    left, _, _, top = bev_extent(grid)
    for instance_id in np.unique(instance[instance > 0]):
        rows, cols = np.nonzero(instance == instance_id)
        x = left + (cols.mean() + 0.5) * grid.resolution_m
        y = top - (rows.mean() + 0.5) * grid.resolution_m
        ax.text(
            x,
            y,
            str(int(instance_id)),
            fontsize=TINY_PT,
            ha="center",
            va="center",
            color="white",
            bbox={"boxstyle": "round,pad=0.1", "fc": instance_color(int(instance_id)), "lw": 0},
        )


def draw_wheel_legend(ax: Axes, *, full_scale_mps: float = MOTION_FULL_SCALE_MPS) -> None:
    """The motion wheel with its directions (forward = up) and its speed scale."""
    ax.imshow(wheel_legend(), origin="upper", extent=(-1.0, 1.0, -1.0, 1.0))
    ax.set_xlim(-1.6, 1.6)
    ax.set_ylim(-1.6, 1.6)
    ax.set_aspect("equal")
    ax.axis("off")
    for text, x, y in (
        ("forward", 0.0, 1.3),
        ("back", 0.0, -1.3),
        ("right", 1.3, 0.0),
        ("left", -1.3, 0.0),
    ):
        ax.text(x, y, text, fontsize=SMALL_PT, ha="center", va="center")
    ax.set_title(
        f"motion: hue = direction\nwhite = at rest, full colour >= {full_scale_mps:g} m/s",
        fontsize=SMALL_PT,
    )


def draw_time_legend(ax: Axes, offsets: Sequence[int]) -> None:
    """Swatches of the time colours of keyframes ``offsets`` (0 = t), with their times."""
    colors = time_colors(len(offsets))
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, len(offsets))
    ax.axis("off")
    for i, (offset, color) in enumerate(zip(offsets, colors, strict=True)):
        y = len(offsets) - 1 - i
        rgb = (float(color[0]), float(color[1]), float(color[2]))
        ax.add_patch(Rectangle((0.05, y + 0.15), 0.3, 0.7, facecolor=rgb, edgecolor="0.5"))
        label = "t" if offset == 0 else f"t{offset:+d}"
        ax.text(
            0.38, y + 0.5, f"{label} ({offset * STEP_S:+.1f} s)", fontsize=SMALL_PT, va="center"
        )
    ax.set_title("time colours", fontsize=SMALL_PT)
