"""``dogm render`` and ``dogm evaluate --report`` end to end through the CLI."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from PIL import Image

from data_schemas import v1
from tests.fixtures.cli import run_cli
from tests.fixtures.stores import write_store


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("render-cli") / "s.zarr"
    write_store(path, (8, 9))
    return path


def test_render_a_window_of_a_scene(store: Path, tmp_path: Path) -> None:
    result = run_cli(
        "render", store, "--out", tmp_path, "--scene", "scene-0001", "--window", "2", "--dpi", "30"
    )
    assert result.exit_code == 0, result.output
    path = tmp_path / "scene-0001_w002.png"
    assert f"wrote {path}" in result.output.replace("\n", "")
    with Image.open(path) as image:
        assert image.format == "PNG"


def test_render_predictions_as_an_animation(store: Path, tmp_path: Path) -> None:
    args = ["render", store, "--out", tmp_path, "--run", "copy-present", "--format", "gif"]
    result = run_cli(*args, "--dpi", "30", "--device", "cpu")
    assert result.exit_code == 0, result.output
    with Image.open(tmp_path / "scene-0000_w000_copy-present.gif") as image:
        assert image.n_frames == v1.WINDOW_FRAMES


def test_samples_need_a_run(store: Path, tmp_path: Path) -> None:
    result = run_cli("render", store, "--out", tmp_path, "--samples", "2")
    assert result.exit_code == 2 and "--samples needs --run" in result.output
    result = run_cli("render", store, "--out", tmp_path, "--run", "copy-present", "--samples", "2")
    assert result.exit_code == 1 and "needs a flow-guided run" in result.output


def test_evaluate_writes_an_offline_report(store: Path, tmp_path: Path) -> None:
    report = tmp_path / "report"
    result = run_cli("evaluate", "copy-present", store, "--split", "val", "--report", report)
    assert result.exit_code == 0, result.output
    page = (report / "index.html").read_text()
    assert "copy-present on" in page and not re.search(r"https?://", page)
    for src in re.findall(r'<img src="([^"]+)"', page):
        assert (report / src).is_file(), src
