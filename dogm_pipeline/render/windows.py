"""``dogm render STORE``: pictures of a store's windows (no model), one file per window."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from data_schemas import v1
from dogm_pipeline.errors import ConfigError
from dogm_pipeline.render.animation import (
    ANIMATION_FORMATS,
    DEFAULT_DPI,
    FORMATS,
    movie_writer,
    save_png,
    write_animation,
)
from dogm_pipeline.render.window_figure import draw_window_frame, frame_figure, window_figure
from dogm_pipeline.render.window_view import WindowView, read_window_view, select_windows


@dataclass(frozen=True, kw_only=True)
class RenderConfig:
    """Which windows to draw and how.

    Attributes:
        out_dir: folder of the pictures (created).
        scene: a scene name (``window`` then counts within it); None: the whole store.
        window: one window (default 0); exclusive with ``all_windows``.
        all_windows: every window of the scene (or of the store).
        fmt: ``png`` (the figure), ``gif`` or ``mp4`` (an animation of the 7 keyframes).
        dpi: resolution of the pictures.
    """

    out_dir: Path
    scene: str | None = None
    window: int | None = None
    all_windows: bool = False
    fmt: str = "png"
    dpi: int = DEFAULT_DPI

    def __post_init__(self) -> None:
        if self.fmt not in FORMATS:
            raise ConfigError(f"format must be one of {list(FORMATS)}, got {self.fmt!r}")
        if self.window is not None and self.all_windows:
            raise ConfigError("give --window K or --all, not both")
        if self.window is not None and self.window < 0:
            raise ConfigError(f"window must be >= 0, got {self.window}")
        if not 10 <= self.dpi <= 600:
            raise ConfigError(f"dpi must be in 10..600, got {self.dpi}")


def output_path(config: RenderConfig, stem: str) -> Path:
    """``<out_dir>/<stem>.<format>``."""
    return config.out_dir / f"{stem}.{config.fmt}"


def write_view(view: WindowView, config: RenderConfig) -> Path:
    """The picture of one window: its figure (png) or its animation (gif, mp4)."""
    if config.fmt in ANIMATION_FORMATS:
        fig: Figure = frame_figure()
        return write_animation(
            fig,
            lambda f, frame: draw_window_frame(f, view, frame),
            v1.WINDOW_FRAMES,
            output_path(config, view.stem),
            fmt=config.fmt,
            dpi=config.dpi,
        )
    return save_png(window_figure(view), output_path(config, view.stem), dpi=config.dpi)


def render_store(store_path: Path, config: RenderConfig) -> list[Path]:
    """Draw the selected windows of a store; returns the files written, in window order.

    Raises:
        StoreError: no store, another schema version, or an incomplete window.
        ConfigError: an unknown scene or a window out of range.
        RenderError: the writer of the format is missing (mp4 without ffmpeg).
    """
    store = v1.open_store(store_path)
    indices = select_windows(
        store, scene=config.scene, window=config.window, all_windows=config.all_windows
    )
    if config.fmt in ANIMATION_FORMATS:
        movie_writer(config.fmt)  # a missing writer fails before any drawing
    return [write_view(read_window_view(store, i), config) for i in indices]
