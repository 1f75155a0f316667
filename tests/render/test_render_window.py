"""A render of a known window puts a vehicle at the pixel its metric position implies, and
``render_store`` writes PNG, GIF (and MP4 when ffmpeg is there) files that decode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from data_schemas import v1
from dogm_pipeline.errors import ConfigError
from dogm_pipeline.render import RenderConfig, RenderError, render_store
from dogm_pipeline.render import animation as animation_module
from dogm_pipeline.render.colors import instance_color, time_colors
from dogm_pipeline.render.window_figure import window_figure
from dogm_pipeline.render.window_view import read_window_view
from dogm_pipeline.storage import WindowArrays
from tests.fixtures.stores import make_window, write_store

#: A parked 4 m x 4 m car 12 m ahead of the ego and 8 m to its left (x forward, y left).
CAR_X_M, CAR_Y_M = 12.0, 8.0
CAR_HALF_M = 2.0
RES = v1.GRID_RESOLUTION_M
HALF = 0.5 * v1.GRID_LENGTH_M


def _cells(lo_m: float, hi_m: float) -> slice:
    """Rows (or columns) whose cells lie in [lo, hi] along -x (or -y) from the grid's edge:
    index i spans HALF - (i + 1) * RES .. HALF - i * RES (CONVENTIONS.md §2)."""
    return slice(round((HALF - hi_m) / RES), round((HALF - lo_m) / RES))


def _known_window(index: int) -> WindowArrays:
    window = make_window(index)
    inputs = window.inputs.copy()
    inputs[:, :5] = 0.0
    inputs[:, v1.INPUT_CHANNELS.index("unknown")] = 1.0
    rows = _cells(CAR_X_M - CAR_HALF_M, CAR_X_M + CAR_HALF_M)
    cols = _cells(CAR_Y_M - CAR_HALF_M, CAR_Y_M + CAR_HALF_M)
    inputs[:, :, rows, cols] = 0.0
    inputs[:, v1.INPUT_CHANNELS.index("static"), rows, cols] = 1.0
    vehicle = np.zeros_like(window.vehicle)
    instance = np.zeros_like(window.instance)
    vehicle[:, rows, cols] = 1.0
    instance[:, rows, cols] = 1
    return WindowArrays(
        **{
            **window.fields(),
            "inputs": inputs,
            "vehicle": vehicle,
            "instance": instance,
            "flow": np.zeros_like(window.flow),
            "flow_valid": np.zeros_like(window.flow_valid),
        }
    )


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("render") / "s.zarr"
    write_store(path, (8, 9), _known_window)
    return path


def _axes(fig: Figure, title: str) -> Axes:
    found = [ax for ax in fig.axes if ax.get_title() == title]
    assert len(found) == 1, [ax.get_title() for ax in fig.axes]
    return found[0]


def _pixel(fig: Figure, ax: Axes, right_m: float, forward_m: float) -> np.ndarray:
    """RGB in [0, 1] of the drawn figure at plot point (right of ego, forward) of ``ax``."""
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)
    pixels = np.asarray(canvas.buffer_rgba())[..., :3] / 255.0
    x, y = ax.transData.transform((right_m, forward_m))
    return pixels[int(round(pixels.shape[0] - y)), int(round(x))]


def test_a_vehicle_is_drawn_where_its_metric_position_says(store: Path) -> None:
    view = read_window_view(v1.open_store(store), 0)
    fig = window_figure(view)
    FigureCanvasAgg(fig).draw()
    # plot axes: right of the ego = -y, forward = +x; the car is ahead on the left
    car = (-CAR_Y_M, CAR_X_M)
    mirrored = [(CAR_Y_M, CAR_X_M), (-CAR_Y_M, -CAR_X_M), (CAR_X_M, -CAR_Y_M)]
    instances = _axes(fig, "instances t")
    # off the centre, where the id is written
    corner = (car[0] + 0.75 * CAR_HALF_M, car[1] - 0.75 * CAR_HALF_M)
    np.testing.assert_allclose(_pixel(fig, instances, *corner), instance_color(1), atol=0.02)
    for point in mirrored:  # a flip of either axis or a transpose would land here
        np.testing.assert_allclose(_pixel(fig, instances, *point), 0.0, atol=0.02)
    dogm = _axes(fig, "DOGM t")
    np.testing.assert_allclose(_pixel(fig, dogm, *car), (0.0, 0.0, 1.0), atol=0.02)  # static
    np.testing.assert_allclose(_pixel(fig, dogm, *mirrored[0]), (1.0, 0.0, 0.0), atol=0.02)
    truth = _axes(fig, f"vehicles t..t+{v1.FUTURE_FRAMES} (truth)")
    last = time_colors(v1.TARGET_FRAMES)[-1]  # parked: the last step lies on top
    np.testing.assert_allclose(_pixel(fig, truth, *car), last, atol=0.02)
    np.testing.assert_allclose(_pixel(fig, truth, *mirrored[0]), 1.0, atol=0.02)


def test_render_store_writes_a_png_per_window(store: Path, tmp_path: Path) -> None:
    written = render_store(
        store, RenderConfig(out_dir=tmp_path, scene="scene-0000", all_windows=True, dpi=30)
    )
    assert [p.name for p in written] == ["scene-0000_w000.png", "scene-0000_w001.png"]
    with Image.open(written[0]) as image:
        assert image.format == "PNG" and image.size[0] > 100


def test_a_gif_steps_through_the_seven_keyframes(store: Path, tmp_path: Path) -> None:
    (path,) = render_store(store, RenderConfig(out_dir=tmp_path, window=1, fmt="gif", dpi=30))
    assert path.name == "scene-0000_w001.gif"
    with Image.open(path) as image:
        assert image.n_frames == v1.WINDOW_FRAMES


def test_mp4_decodes_or_names_the_missing_writer(store: Path, tmp_path: Path) -> None:
    config = RenderConfig(out_dir=tmp_path, fmt="mp4", dpi=30)
    if not animation_module.FFMpegWriter.isAvailable():
        with pytest.raises(RenderError, match="FFMpegWriter.*ffmpeg"):
            render_store(store, config)
        assert not any(tmp_path.iterdir())
        return
    import cv2

    (path,) = render_store(store, config)
    capture = cv2.VideoCapture(str(path))
    frames = 0
    while capture.read()[0]:
        frames += 1
    assert frames == v1.WINDOW_FRAMES


def test_a_missing_ffmpeg_is_a_clear_error(
    store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(
        animation_module.FFMpegWriter, "isAvailable", classmethod(lambda cls: False)
    )
    with pytest.raises(RenderError, match="--format mp4 needs matplotlib's FFMpegWriter"):
        render_store(store, RenderConfig(out_dir=tmp_path, fmt="mp4"))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scene": "nope"}, "scene 'nope' is not in store"),
        (
            {"scene": "scene-0000", "window": 2},
            r"window 2 is out of range: scene scene-0000 has windows 0..1",
        ),
        ({"window": 99}, "window 99 is out of range"),
    ],
)
def test_bad_selections_say_what_exists(
    store: Path, tmp_path: Path, kwargs: dict, match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        render_store(store, RenderConfig(out_dir=tmp_path, **kwargs))


def test_bad_configs_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="format must be one of"):
        RenderConfig(out_dir=tmp_path, fmt="jpg")
    with pytest.raises(ConfigError, match="not both"):
        RenderConfig(out_dir=tmp_path, window=1, all_windows=True)
