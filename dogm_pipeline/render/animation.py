"""Figures to files and pixels: PNG, RGB arrays, and animations through matplotlib's writers (GIF, MP4).

GIF goes through matplotlib's ``PillowWriter`` (Pillow comes with matplotlib); MP4 through
``FFMpegWriter``, which needs an ``ffmpeg`` executable: without one, a :class:`RenderError`
names the missing writer instead of a traceback from inside matplotlib.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.animation import AbstractMovieWriter, FFMpegWriter, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dogm_pipeline.render.errors import RenderError

FigureFormat = Literal["png", "gif", "mp4"]
FORMATS: tuple[str, ...] = ("png", "gif", "mp4")
ANIMATION_FORMATS: tuple[str, ...] = ("gif", "mp4")
#: Resolution of written pictures (dots per inch of the figure sizes in inches).
DEFAULT_DPI = 100
#: Frames per second of the animations: one keyframe per second, slow enough to read.
ANIMATION_FPS = 1


def save_png(fig: Figure, path: Path, *, dpi: int = DEFAULT_DPI) -> Path:
    """Write ``fig`` as a PNG (its folder created); returns ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=dpi)
    return path


def figure_rgb(fig: Figure, *, dpi: int = DEFAULT_DPI) -> np.ndarray:
    """(H, W, 3) uint8 RGB pixels of ``fig`` drawn by the Agg backend (e.g. for TensorBoard)."""
    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def movie_writer(fmt: str, fps: int = ANIMATION_FPS) -> AbstractMovieWriter:
    """The matplotlib writer of an animation format.

    Raises:
        RenderError: an unknown format, or mp4 without ffmpeg on the PATH.
    """
    if fmt == "gif":
        return PillowWriter(fps=fps)
    if fmt == "mp4":
        if not FFMpegWriter.isAvailable():
            raise RenderError(
                "--format mp4 needs matplotlib's FFMpegWriter, and no ffmpeg executable was "
                "found on the PATH; install ffmpeg (e.g. apt-get install ffmpeg) or use "
                "--format gif"
            )
        return FFMpegWriter(fps=fps)  # h264, yuv420p, even frame sizes: matplotlib sees to it
    raise RenderError(f"animation format must be one of {list(ANIMATION_FORMATS)}, got {fmt!r}")


def write_animation(
    fig: Figure,
    draw_frame: Callable[[Figure, int], None],
    num_frames: int,
    path: Path,
    *,
    fmt: str,
    dpi: int = DEFAULT_DPI,
    fps: int = ANIMATION_FPS,
) -> Path:
    """Draw ``num_frames`` frames into ``fig`` (``draw_frame(fig, i)`` redraws it) and write
    them as one animation of format ``fmt`` (gif or mp4); returns ``path``."""
    if num_frames < 1:
        raise ValueError(f"num_frames must be >= 1, got {num_frames}")
    writer = movie_writer(fmt, fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    with writer.saving(fig, str(path), dpi):
        for frame in range(num_frames):
            draw_frame(fig, frame)
            writer.grab_frame()
    return path
