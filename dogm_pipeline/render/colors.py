"""The colour code of every picture: DOGM states, the motion wheel, time colours, instances.

The one owner: ``dogm filter``'s PNGs, ``dogm render``, the prediction figures and the
TensorBoard images all colour through these functions, so a colour means the same in each.

- DOGM states (the paper's Fig. 2 and CONVENTIONS.md §3): red = unknown, green = dynamic,
  blue = static, each channel its probability; free is black (all three 0).
- Motion wheel: a vector drawn on a grid image, channel 0 along columns (image right),
  channel 1 along rows (image down), gets the hue of its direction *on the screen* (right
  red, up yellow-green, left cyan, down violet: matplotlib's HSV wheel turning
  counter-clockwise from the right), a saturation growing with its length (white when at
  rest, full colour from ``full_scale`` on) and a brightness equal to a weight (the occupied
  mass of a DOGM cell, the coverage of a vehicle cell; 0 gives black). :func:`wheel_legend`
  colours a disk of vectors with the same function, so the legend cannot disagree with the
  panels: forward motion (up the image) has the colour at the top of the wheel.
- Time colours: matplotlib's ``magma`` from black (the present) through purple, as the
  paper's Fig. 3 codes 0 s to 2 s; :func:`time_composite` lays steps over each other,
  the later on top.
- Instances: matplotlib's qualitative ``tab20``, id 0 black.

numpy and matplotlib's colour functions only (no pyplot, no figure).
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import hsv_to_rgb
from numpy.typing import NDArray

#: The DOGM state that each RGB channel shows, in order (the paper's R, G, B).
RGB_STATES: tuple[str, str, str] = ("unknown", "dynamic", "static")
#: Colour of the present and of the last future step along :data:`TIME_COLORMAP`.
TIME_COLORMAP = "magma"
TIME_RANGE: tuple[float, float] = (0.0, 0.8)
INSTANCE_COLORMAP = "tab20"
#: Speed (m/s) from which the motion wheel is fully saturated, in every picture.
MOTION_FULL_SCALE_MPS = 10.0


def to_uint8(rgb: NDArray[np.floating]) -> NDArray[np.uint8]:
    """(..., 3) float RGB in [0, 1] -> uint8, rounded."""
    return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def dogm_rgb(
    unknown: NDArray[np.floating], dynamic: NDArray[np.floating], static: NDArray[np.floating]
) -> NDArray[np.floating]:
    """(H, W, 3) RGB in [0, 1] of three (H, W) state probabilities, in their float dtype.

    R = unknown, G = dynamic, B = static (:data:`RGB_STATES`); free cells (all three 0) are
    black. The predictor's input channels 0..2 are these three, in this order. (The dtype
    is kept so that ``dogm filter``'s float32 grids give the same bytes as ever.)
    """
    rgb = np.stack([unknown, dynamic, static], axis=-1)
    if not np.issubdtype(rgb.dtype, np.floating):
        rgb = rgb.astype(np.float64)
    return np.clip(rgb, 0.0, 1.0)


def motion_rgb(
    along_col: NDArray[np.floating],
    along_row: NDArray[np.floating],
    *,
    full_scale: float,
    weight: NDArray[np.floating] | float = 1.0,
) -> NDArray[np.float64]:
    """(H, W, 3) float64 RGB of a vector field on a grid image (the motion wheel).

    Args:
        along_col: (H, W) component along columns (image right), any unit.
        along_row: (H, W) component along rows (image down), same unit.
        full_scale: length (same unit) from which the colour is fully saturated.
        weight: brightness in [0, 1], (H, W) or a scalar: 0 draws black (no thing there).

    Returns:
        Hue = direction on the screen (counter-clockwise from the right: right red, up
        yellow-green, left cyan, down violet), saturation = min(length / full_scale, 1),
        value = weight.
    """
    if not full_scale > 0:
        raise ValueError(f"full_scale must be > 0, got {full_scale}")
    u = np.asarray(along_col, dtype=np.float64)
    v = np.asarray(along_row, dtype=np.float64)
    # the screen's "up" is -row: the angle is measured counter-clockwise as seen
    hue = (np.arctan2(-v, u) / (2.0 * np.pi)) % 1.0
    sat = np.clip(np.hypot(u, v) / full_scale, 0.0, 1.0)
    val = np.clip(np.broadcast_to(np.asarray(weight, dtype=np.float64), u.shape), 0.0, 1.0)
    return hsv_to_rgb(np.stack([hue, sat, val], axis=-1))


def wheel_legend(size_px: int = 101) -> NDArray[np.float64]:
    """(size_px, size_px, 4) RGBA image of the motion wheel for a legend.

    Pixel (r, c) shows the vector from the image centre to it (along columns: c - centre;
    along rows: r - centre) coloured by :func:`motion_rgb` with ``full_scale`` = the
    radius; outside the disk it is transparent. Draw it with ``origin="upper"``.
    """
    if size_px < 3:
        raise ValueError(f"size_px must be >= 3, got {size_px}")
    centre = 0.5 * (size_px - 1)
    idx = np.arange(size_px, dtype=np.float64) - centre
    rows, cols = np.meshgrid(idx, idx, indexing="ij")
    rgb = motion_rgb(cols, rows, full_scale=centre)
    alpha = (np.hypot(rows, cols) <= centre).astype(np.float64)
    return np.concatenate([rgb, alpha[..., None]], axis=-1)


def time_colors(num_steps: int) -> NDArray[np.float64]:
    """(num_steps, 3) RGB of consecutive time steps, black (first) through purple (last)."""
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    cmap = colormaps[TIME_COLORMAP]
    stops = np.linspace(TIME_RANGE[0], TIME_RANGE[1], num_steps)
    return np.asarray(cmap(stops))[:, :3].astype(np.float64)


def time_composite(
    grids: NDArray[np.floating],
    colors: NDArray[np.floating],
    *,
    background: tuple[float, float, float] = (1.0, 1.0, 1.0),
) -> NDArray[np.float64]:
    """(H, W, 3) RGB of T grids laid over each other, the later on top.

    Args:
        grids: (T, H, W) probabilities / coverage in [0, 1], in time order.
        colors: (T, 3) RGB of each step (:func:`time_colors`).
        background: colour where every grid is 0.

    Each step is alpha-blended over the steps before it with its own value as the alpha,
    so a cell certain at the last step shows that step's colour, and the trail of earlier
    steps shows where later ones do not cover it.
    """
    g = np.clip(np.asarray(grids, dtype=np.float64), 0.0, 1.0)
    c = np.asarray(colors, dtype=np.float64)
    if g.ndim != 3 or c.shape != (g.shape[0], 3):
        raise ValueError(f"grids must be (T, H, W) and colors (T, 3), got {g.shape}, {c.shape}")
    out = np.empty((*g.shape[1:], 3), dtype=np.float64)
    out[:] = background
    for step in range(g.shape[0]):
        alpha = g[step][..., None]
        out = out * (1.0 - alpha) + c[step] * alpha
    return out


def instance_rgb(instance: NDArray[np.integer]) -> NDArray[np.float64]:
    """(H, W, 3) RGB of an (H, W) instance-id map: id 0 black, id i colour (i - 1) of tab20."""
    ids = np.asarray(instance)
    cmap = colormaps[INSTANCE_COLORMAP]
    table = np.asarray(cmap(np.arange(cmap.N)))[:, :3]
    rgb = table[(np.maximum(ids, 1) - 1) % cmap.N]
    rgb[ids <= 0] = 0.0
    return rgb.astype(np.float64)


def instance_color(instance_id: int) -> tuple[float, float, float]:
    """The colour :func:`instance_rgb` gives ``instance_id`` (>= 1)."""
    rgb = instance_rgb(np.array([[instance_id]]))[0, 0]
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]))
