"""Prediction figures like the paper's Fig. 3, and their animation frames.

:func:`prediction_figure`, on the 60 m grid with forward up:
    row 1: the DOGM at t with the semantics channel in white (the paper's first column),
    the truth at t..t+4, the predicted semantic grids Y_hat_t..t+4 and the warped grids
    W_t..t+4, all in the time colours (black = t, purple later), the truth at t+4
    outlined on the predictions; the wheel legend;
    row 2: truth and predicted motion (the negated backward flow) at t+1 and t+4 on the
    wheel; the time legend;
    row 3 (with CVAE samples): each sample's warped (else semantic) future and the mean
    of the samples (the per-cell frequency of occupancy the paper shows).
:func:`draw_prediction_frame`: keyframe t-2..t+4 of the window with the prediction at it.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from data_schemas import v1
from dogm_pipeline.geometry import GridSpec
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
)
from dogm_pipeline.render.style import FIGURE_TITLE_PT
from dogm_pipeline.render.window_figure import PANEL_IN, frame_figure, gt_motion_panel_image
from dogm_pipeline.render.window_view import WindowView
from predictor.figures.prediction_view import PredictionView

_KIND_TITLES = {"semantic": "semantic Y", "warped": "warped W"}


def dogm_with_semantics(inputs: np.ndarray) -> np.ndarray:
    """(H, W, 3) DOGM colours of one keyframe's inputs with the semantics channel in white."""
    rgb = dogm_image(inputs)
    semantics = np.clip(inputs[v1.INPUT_CHANNELS.index("semantics")], 0.0, 1.0)[..., None]
    return rgb * (1.0 - semantics) + semantics


def predicted_motion_image(pred: PredictionView, step: int, grid: GridSpec) -> np.ndarray | None:
    """(H, W, 3) predicted motion at t+step, bright where the model predicts a vehicle."""
    if pred.flow_cells is None:
        return None
    occupancy = pred.sequence("warped")
    if occupancy is None:
        occupancy = pred.sequence("semantic")
    weight = np.ones_like(pred.present) if occupancy is None else occupancy[step]
    return flow_motion_image(pred.flow_cells[step - 1], weight, grid.resolution_m)


def _prediction_panel(
    ax: Axes, view: WindowView, pred: PredictionView, kind: str, *, title: str
) -> None:
    grids = pred.sequence(kind)
    if grids is None:
        blank_panel(ax, view.grid, title=title, note=f"no {kind} output")
    else:
        draw_time_composite(ax, grids, view.grid, title=title, outline=view.vehicle[-1])
    draw_ego(ax, view.ego, view.grid)


def _sample_kind(pred: PredictionView) -> str:
    return "warped" if pred.warped is not None else "semantic"


def prediction_figure(view: WindowView, pred: PredictionView) -> Figure:
    """The Fig. 3-like figure of one window and its prediction (module docstring)."""
    last = v1.FUTURE_FRAMES
    cols = 5
    samples = pred.samples
    rows = 3 if samples else 2
    width = max(cols, len(samples) + 1)
    fig = Figure(figsize=(width * PANEL_IN, rows * PANEL_IN + 0.6), layout="constrained")
    fig.suptitle(
        f"{view.label}, predicted by {pred.label} (truth at t+{last} outlined in blue)",
        fontsize=FIGURE_TITLE_PT,
    )
    subfigs = np.atleast_1d(fig.subfigures(rows, 1))  # type: ignore[arg-type]
    grid = view.grid
    top = subfigs[0].subplots(1, cols)
    show_grid(
        top[0],
        dogm_with_semantics(view.inputs[v1.PRESENT_INDEX]),
        grid,
        title="DOGM t, semantics white",
    )
    draw_ego(top[0], view.ego, grid)
    draw_time_composite(top[1], view.vehicle, grid, title=f"truth t..t+{last}")
    draw_ego(top[1], view.ego, grid)
    for ax, kind in ((top[2], "semantic"), (top[3], "warped")):
        _prediction_panel(ax, view, pred, kind, title=f"{_KIND_TITLES[kind]} t..t+{last}")
    draw_wheel_legend(top[4])

    middle = subfigs[1].subplots(1, cols)
    for i, step in enumerate((1, last)):
        ax = middle[2 * i]
        show_grid(ax, gt_motion_panel_image(view, step), grid, title=f"truth motion t+{step}")
        draw_ego(ax, view.ego, grid)
        ax = middle[2 * i + 1]
        image = predicted_motion_image(pred, step, grid)
        if image is None:
            blank_panel(ax, grid, title=f"predicted motion t+{step}", note="no flow output")
        else:
            show_grid(ax, image, grid, title=f"predicted motion t+{step}")
        draw_ego(ax, view.ego, grid)
    draw_time_legend(middle[4], v1.TARGET_TIME_OFFSETS)

    if samples:
        kind = _sample_kind(pred)
        bottom = np.atleast_1d(subfigs[2].subplots(1, len(samples) + 1))
        for ax, sample in zip(bottom, samples, strict=False):
            _prediction_panel(ax, view, sample, kind, title=f"{sample.label}: {kind}")
        futures = np.mean([getattr(s, kind) for s in samples], axis=0)
        mean = PredictionView(
            label="mean",
            present=np.mean([s.present for s in samples], axis=0),
            semantic=futures if kind == "semantic" else None,
            warped=futures if kind == "warped" else None,
            flow_cells=None,
        )
        _prediction_panel(
            bottom[len(samples)], view, mean, kind, title=f"mean of {len(samples)} samples"
        )
    return fig


def prediction_frame_figure() -> Figure:
    """An empty figure of the size :func:`draw_prediction_frame` fills."""
    return frame_figure(panels=6)


def draw_prediction_frame(fig: Figure, view: WindowView, pred: PredictionView, frame: int) -> None:
    """Keyframe ``frame`` (0 = t-2 .. 6 = t+4) into an emptied ``fig``: the DOGM (inputs),
    the truth, the predicted semantic and warped grids, the predicted motion."""
    if not 0 <= frame < v1.WINDOW_FRAMES:
        raise ValueError(f"frame must be in 0..{v1.WINDOW_FRAMES - 1}, got {frame}")
    fig.clear()
    axes = fig.subplots(1, 6)
    draw_wheel_legend(axes[5])
    grid = view.grid
    offset = v1.FRAME_OFFSETS[frame]
    label = "t" if offset == 0 else f"t{offset:+d}"
    fig.suptitle(
        f"{view.label}, {pred.label}: {label} ({offset * STEP_S:+.1f} s)", fontsize=FIGURE_TITLE_PT
    )
    if frame < v1.INPUT_FRAMES:
        show_grid(axes[0], dogm_with_semantics(view.inputs[frame]), grid, title=f"DOGM {label}")
    else:
        blank_panel(axes[0], grid, title=f"DOGM {label}", note="no input after t")
    step = frame - v1.PRESENT_INDEX
    if step < 0:
        for ax, title in zip(axes[1:4], ("truth", "semantic Y", "warped W"), strict=True):
            blank_panel(ax, grid, title=f"{title} {label}", note="predictions from t on")
    else:
        draw_instances(axes[1], view.instance[step], grid, title=f"truth {label}")
        for ax, kind in ((axes[2], "semantic"), (axes[3], "warped")):
            grids = pred.sequence(kind)
            title = f"{_KIND_TITLES[kind]} {label}"
            if grids is None:
                blank_panel(ax, grid, title=title, note=f"no {kind} output")
            else:
                colour = np.repeat(grids[step][..., None], 3, axis=-1)
                show_grid(ax, colour, grid, title=title)
    image = predicted_motion_image(pred, step, grid) if step >= 1 else None
    if image is None:
        note = "flow from t+1 on" if step < 1 else "no flow output"
        blank_panel(axes[4], grid, title=f"predicted motion {label}", note=note)
    else:
        show_grid(axes[4], image, grid, title=f"predicted motion {label}")
    pose = view.ego_pose(frame)
    for ax in axes[:5]:
        draw_ego(ax, view.ego, grid, pose=pose)
