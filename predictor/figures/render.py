"""``dogm render STORE --run RUN``: windows of a store with a model's predictions."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from data_schemas import v1
from dogm_pipeline.render.animation import (
    ANIMATION_FORMATS,
    movie_writer,
    save_png,
    write_animation,
)
from dogm_pipeline.render.window_view import WindowView, select_windows
from dogm_pipeline.render.windows import RenderConfig, output_path
from predictor.errors import ConfigError
from predictor.figures.prediction_figure import (
    draw_prediction_frame,
    prediction_figure,
    prediction_frame_figure,
)
from predictor.figures.prediction_view import PredictionView, predict, window_from_loader


@dataclass(frozen=True, kw_only=True)
class PredictionRenderConfig:
    """How to predict the windows that are drawn.

    Attributes:
        run: run directory of ``dogm train``, or ``copy-present``.
        samples: CVAE samples drawn side by side (0: the deterministic prediction only).
        seed: seeds the samples.
        device: ``auto``, ``cpu`` or ``cuda[:i]``.
    """

    run: str
    samples: int = 0
    seed: int = 0
    device: str = "auto"

    def __post_init__(self) -> None:
        if not 0 <= self.samples <= 16:
            raise ConfigError(f"samples must be in 0..16 (one panel each), got {self.samples}")


def write_prediction_view(
    view: WindowView, pred: PredictionView, config: RenderConfig, suffix: str
) -> Path:
    """The prediction figure (png) or animation (gif, mp4) of one window."""
    path = output_path(config, f"{view.stem}_{suffix}")
    if config.fmt in ANIMATION_FORMATS:
        fig: Figure = prediction_frame_figure()
        return write_animation(
            fig,
            lambda f, frame: draw_prediction_frame(f, view, pred, frame),
            v1.WINDOW_FRAMES,
            path,
            fmt=config.fmt,
            dpi=config.dpi,
        )
    return save_png(prediction_figure(view, pred), path, dpi=config.dpi)


def render_predictions(
    store_path: Path, config: RenderConfig, prediction: PredictionRenderConfig
) -> list[Path]:
    """Predict and draw the selected windows of a store; returns the files written.

    Files are ``<scene>_w<k>_<run name>.<format>``.

    Raises:
        StoreError, CheckpointError: no store or no run.
        ConfigError: an unknown scene, a window out of range or not complete, samples of a
            deterministic model.
        RenderError: the writer of the format is missing (mp4 without ffmpeg).
    """
    from predictor.data.dataset import WindowDataset
    from predictor.evaluate import load_predictor
    from predictor.train import resolve_device

    store = v1.open_store(store_path)
    indices = select_windows(
        store, scene=config.scene, window=config.window, all_windows=config.all_windows
    )
    if config.fmt in ANIMATION_FORMATS:
        movie_writer(config.fmt)  # a missing writer fails before the model loads
    label, model, _ = load_predictor(prediction.run)
    model = model.to(resolve_device(prediction.device)).eval()
    dataset = WindowDataset(store_path)
    suffix = Path(prediction.run).name
    written = []
    for index in indices:
        view, batch = window_from_loader(dataset, store, index)
        pred = predict(model, batch, label, samples=prediction.samples, seed=prediction.seed)
        written.append(write_prediction_view(view, pred, config, suffix))
    return written
