"""The figure of one window (its DOGM inputs and its ground truth) and its animation frames.

:func:`window_figure`: two rows on the same 60 m grid, forward up:
    inputs: DOGM at t-2, t-1, t (R unknown, G dynamic, B static, free black), the DOGM
    velocity at t on the motion wheel, the semantics channel at t, the wheel's legend;
    truth: vehicles at t..t+4 in the time colours, the motion of the backward flow at t+1
    and t+4 on the wheel, instance ids at t and t+4, the time legend.
:func:`draw_window_frame`: one keyframe t-2..t+4 of the window (DOGM, velocity, vehicles,
flow where they exist), for an animation that steps through the seven.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from data_schemas import v1
from dogm_pipeline.render.bev_axes import draw_ego
from dogm_pipeline.render.panels import (
    STEP_S,
    blank_panel,
    dogm_image,
    draw_instances,
    draw_time_composite,
    draw_time_legend,
    draw_wheel_legend,
    flow_motion_image,
    show_grid,
    velocity_image,
)
from dogm_pipeline.render.style import FIGURE_TITLE_PT
from dogm_pipeline.render.window_view import WindowView

#: Size of one panel in inches.
PANEL_IN = 2.1


def _offset_label(offset: int) -> str:
    return "t" if offset == 0 else f"t{offset:+d}"


def gt_motion_panel_image(view: WindowView, step: int) -> np.ndarray:
    """(H, W, 3) motion image of the GT flow of future step ``step`` (1 = t+1)."""
    weight = view.flow_valid[step - 1].astype(np.float64)
    return flow_motion_image(view.flow[step - 1], weight, view.grid.resolution_m)


def window_figure(view: WindowView) -> Figure:
    """The two-row figure of a window (see the module docstring)."""
    cols = 6
    fig = Figure(figsize=(cols * PANEL_IN, 2 * PANEL_IN + 0.5), layout="constrained")
    axes = fig.subplots(2, cols)
    grid = view.grid
    fig.suptitle(
        f"{view.label}: DOGM inputs (R unknown, G dynamic, B static, free black) and ground truth",
        fontsize=FIGURE_TITLE_PT,
    )
    present = v1.PRESENT_INDEX
    for i, offset in enumerate(v1.INPUT_TIME_OFFSETS):
        ax = axes[0, i]
        show_grid(ax, dogm_image(view.inputs[i]), grid, title=f"DOGM {_offset_label(offset)}")
        draw_ego(ax, view.ego, grid, pose=view.ego_pose(i))
    ax = axes[0, 3]
    show_grid(ax, velocity_image(view.inputs[present]), grid, title="DOGM velocity t")
    draw_ego(ax, view.ego, grid)
    ax = axes[0, 4]
    semantics = view.channel("semantics")[present]
    show_grid(ax, np.repeat(semantics[..., None], 3, axis=-1), grid, title="semantics t")
    draw_ego(ax, view.ego, grid)
    draw_wheel_legend(axes[0, 5])

    last = v1.FUTURE_FRAMES
    ax = axes[1, 0]
    draw_time_composite(ax, view.vehicle, grid, title=f"vehicles t..t+{last} (truth)")
    draw_ego(ax, view.ego, grid)
    for ax, step in ((axes[1, 1], 1), (axes[1, 2], last)):
        show_grid(ax, gt_motion_panel_image(view, step), grid, title=f"truth motion t+{step}")
        draw_ego(ax, view.ego, grid)
    for ax, k in ((axes[1, 3], 0), (axes[1, 4], last)):
        draw_instances(ax, view.instance[k], grid, title=f"instances {_offset_label(k)}")
        draw_ego(ax, view.ego, grid)
    draw_time_legend(axes[1, 5], v1.TARGET_TIME_OFFSETS)
    return fig


#: Fixed margins of the animation frames: a layout engine per frame would cost more than
#: drawing the frame.
FRAME_MARGINS = {"left": 0.05, "right": 0.99, "bottom": 0.17, "top": 0.8, "wspace": 0.45}


def frame_figure(panels: int = 5) -> Figure:
    """An empty figure of the size :func:`draw_window_frame` fills (``panels`` across)."""
    fig = Figure(figsize=(panels * PANEL_IN, PANEL_IN + 0.5))
    fig.subplots_adjust(**FRAME_MARGINS)
    return fig


def draw_window_frame(fig: Figure, view: WindowView, frame: int) -> None:
    """Keyframe ``frame`` (0 = t-2 .. 6 = t+4) of the window into an emptied ``fig``.

    Panels: DOGM, DOGM velocity, vehicles with their instance ids, truth motion; each
    with the ego at that keyframe's pose in the window's frame. Inputs exist at t-2..t,
    vehicles at t..t+4, flow at t+1..t+4; the other panels say so.
    """
    if not 0 <= frame < v1.WINDOW_FRAMES:
        raise ValueError(f"frame must be in 0..{v1.WINDOW_FRAMES - 1}, got {frame}")
    fig.clear()
    axes = fig.subplots(1, 5)
    grid = view.grid
    offset = v1.FRAME_OFFSETS[frame]
    label = _offset_label(offset)
    fig.suptitle(f"{view.label}: {label} ({offset * STEP_S:+.1f} s)", fontsize=FIGURE_TITLE_PT)
    pose = view.ego_pose(frame)
    if frame < v1.INPUT_FRAMES:
        show_grid(axes[0], dogm_image(view.inputs[frame]), grid, title=f"DOGM {label}")
        show_grid(axes[1], velocity_image(view.inputs[frame]), grid, title=f"velocity {label}")
    else:
        blank_panel(axes[0], grid, title=f"DOGM {label}", note="no input after t")
        blank_panel(axes[1], grid, title=f"velocity {label}", note="no input after t")
    target = frame - v1.PRESENT_INDEX
    if target >= 0:
        draw_instances(axes[2], view.instance[target], grid, title=f"vehicles {label} (truth)")
    else:
        blank_panel(axes[2], grid, title=f"vehicles {label}", note="truth from t on")
    if target >= 1:
        show_grid(axes[3], gt_motion_panel_image(view, target), grid, title=f"truth motion {label}")
    else:
        blank_panel(axes[3], grid, title=f"truth motion {label}", note="flow from t+1 on")
    for ax in axes[:4]:
        draw_ego(ax, view.ego, grid, pose=pose)
    draw_wheel_legend(axes[4])
