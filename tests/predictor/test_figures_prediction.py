"""Prediction figures: the window as the loader served it, the model's grids where the model
put them, CVAE samples side by side."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from data_schemas import v1
from dogm_pipeline.render.colors import time_colors
from dogm_pipeline.render.window_view import read_window_view
from dogm_pipeline.storage import WindowArrays
from predictor.baselines.copy_present import CopyPresent
from predictor.config import preset
from predictor.data.dataset import WindowDataset
from predictor.errors import ConfigError
from predictor.figures.prediction_figure import prediction_figure
from predictor.figures.prediction_view import predict, preview_window, window_from_loader
from predictor.model import build_model
from tests.fixtures.stores import make_window, write_store


def _window_with_semantics(index: int) -> WindowArrays:
    """make_window with its semantics channel set to the vehicle at t."""
    window = make_window(index)
    inputs = window.inputs.copy()
    inputs[:, v1.INPUT_CHANNELS.index("semantics")] = window.vehicle[0]
    return WindowArrays(**{**window.fields(), "inputs": inputs})


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("pred") / "s.zarr"
    write_store(path, (8, 9), _window_with_semantics)
    return path


def test_the_loader_view_is_the_stored_window(store: Path) -> None:
    opened = v1.open_store(store)
    dataset = WindowDataset(store)
    view, batch = window_from_loader(dataset, opened, 3)
    stored = read_window_view(opened, 3)
    assert (view.scene, view.window_in_scene, view.split) == ("scene-0001", 1, "val")
    assert batch.index.tolist() == [3]
    for name in ("inputs", "vehicle", "flow", "flow_valid", "instance", "frame_pose"):
        np.testing.assert_allclose(getattr(view, name), getattr(stored, name), err_msg=name)
    assert preview_window(store, ["val"])[0].index == 2  # type: ignore[index]
    assert preview_window(store, ["test", None])[0].index == 0  # type: ignore[index]


def test_copy_present_is_drawn_where_the_semantics_are(store: Path) -> None:
    view, batch = window_from_loader(WindowDataset(store), v1.open_store(store), 0)
    pred = predict(CopyPresent(), batch, "copy-present")
    assert pred.warped is None and pred.flow_cells is None and not pred.samples
    fig = prediction_figure(view, pred)
    FigureCanvasAgg(fig).draw()
    (ax,) = [a for a in fig.axes if a.get_title() == f"semantic Y t..t+{v1.FUTURE_FRAMES}"]
    pixels = np.asarray(fig.canvas.buffer_rgba())[..., :3] / 255.0  # type: ignore[attr-defined]
    half, res = 0.5 * v1.GRID_LENGTH_M, v1.GRID_RESOLUTION_M

    def colour_at(row: int, col: int) -> np.ndarray:
        x, y = ax.transData.transform(((col + 0.5) * res - half, half - (row + 0.5) * res))
        return pixels[int(round(pixels.shape[0] - y)), int(round(x))]

    # make_window's vehicle at t covers rows 100..107, cols 50..69; copied to every step,
    # the last step lies on top
    np.testing.assert_allclose(colour_at(103, 60), time_colors(v1.TARGET_FRAMES)[-1], atol=0.02)
    np.testing.assert_allclose(colour_at(10, 200), 1.0, atol=0.02)  # white: nothing predicted
    np.testing.assert_allclose(colour_at(103, 179), 1.0, atol=0.02)  # mirrored left-right
    titles = [a.get_title() for a in fig.axes]
    assert f"warped W t..t+{v1.FUTURE_FRAMES}" in titles and "predicted motion t+1" in titles


def test_flow_guided_samples_are_drawn_side_by_side(store: Path) -> None:
    view, batch = window_from_loader(WindowDataset(store), v1.open_store(store), 0)
    model = build_model(preset("tiny").model)
    pred = predict(model, batch, "tiny", samples=2, seed=1)
    p, h, w = v1.FUTURE_FRAMES, v1.GRID_CELLS, v1.GRID_CELLS
    assert pred.semantic is not None and pred.semantic.shape == (p, h, w)
    assert pred.flow_cells is not None and pred.flow_cells.shape == (p, 2, h, w)
    assert len(pred.samples) == 2 and pred.sequence("warped").shape == (p + 1, h, w)  # type: ignore[union-attr]
    titles = [a.get_title() for a in prediction_figure(view, pred).axes]
    assert {"sample 1: warped", "sample 2: warped", "mean of 2 samples"} <= set(titles)
    with pytest.raises(ConfigError, match="needs a flow-guided run"):
        predict(CopyPresent(), batch, "copy-present", samples=2)


def test_the_present_is_black_in_the_time_colours() -> None:
    # the paper's Fig. 3: 0 s black, later steps towards purple
    colours = time_colors(v1.TARGET_FRAMES)
    assert colours[0].max() < 0.05 and colours[-1].max() > 0.5
