"""dogm benchmark end to end on a tiny world: every stage, the tables, resume, extension of
the step schedule, and refusal of a folder made with other data options."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import torch

from data_schemas import v1
from tests.fixtures.cli import error_line, run_cli
from tests.fixtures.training import count_training_steps
from tests.fixtures.worlds import small_config_file

torch.set_num_threads(1)

ROWS = ("tiny-both-vel", "tiny-both-novel")


def _args(out: Path, config: Path, steps: str = "1,2", scenes: int = 2) -> list[str | Path]:
    return [
        "benchmark",
        out,
        "--scenes",
        str(scenes),
        "--val-scenes",
        "1",
        "--seconds",
        "4",
        "--rows",
        ",".join(ROWS),
        "--seeds",
        "2",
        "--steps",
        steps,
        "--camera-steps",
        "2",
        "--batch-size",
        "1",
        "--max-windows",
        "2",
        "--device",
        "cpu",
        "--config",
        config,
    ]


def test_benchmark_end_to_end_resume_and_refusal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "bench"
    config = small_config_file(tmp_path)
    steps = count_training_steps(monkeypatch)
    result = run_cli(*_args(out, config))
    assert result.exit_code == 0, result.output
    # 3 stores x 2 seeds, each row trained to 2 steps (1 + 1 across the two curve points)
    assert steps == Counter({row: 3 * 2 * 2 for row in ROWS})

    for semantics in ("none", "lss", "gt"):
        store = v1.open_store(out / "stores" / f"{semantics}.zarr")
        assert store.attributes.semantics == semantics
        assert (out / "runs" / semantics / "copy-present.json").is_file()
        for seed in (0, 1):
            for n in (1, 2):
                point = json.loads(
                    (
                        out / "runs" / semantics / f"seed-{seed}" / "curve" / f"steps-{n}.json"
                    ).read_text()
                )
                assert list(point["runs"]) == list(ROWS)
                assert point["runs"]["tiny-both-vel"]["metrics"]["moving"] is not None
            assert (out / "runs" / semantics / f"seed-{seed}" / "report" / "index.html").is_file()

    results = json.loads((out / "benchmark-results.json").read_text())
    # both rows have semantic and warped grids: 2 rows x 2 grids x 3 stores
    assert len(results["rows"]) == 12
    assert {r["seeds"] == [0, 1] for r in results["rows"]} == {True}
    assert {(e["effect"], e["row"]) for e in results["effects"]} >= {
        ("velocity in", "tiny-both-vel - tiny-both-novel"),
        ("semantics lss - none", "tiny-both-vel"),
        ("semantics gt - none", "tiny-both-vel"),
    }
    assert results["bars"]["best"]["row"] in ROWS
    assert {"world", "camera", "store-none", "store-lss", "store-gt"} <= set(results["stages"])
    md = (out / "benchmark.md").read_text()
    for fragment in (
        "copy-present",
        "Learning curves",
        "Effects on moving vehicles",
        "ΔIoU moving",
    ):
        assert fragment in md
    assert md in result.output
    assert (out / "learning-curves.png").stat().st_size > 0

    # Rerun: nothing is trained again and the tables are the same.
    steps.clear()
    again = run_cli(*_args(out, config))
    assert again.exit_code == 0, again.output
    assert not steps
    assert (out / "benchmark.md").read_text() == md

    # A longer schedule resumes every run from its checkpoint: one more step each.
    longer = run_cli(*_args(out, config, steps="1,2,3"))
    assert longer.exit_code == 0, longer.output
    assert steps == Counter({row: 3 * 2 for row in ROWS})
    assert "3 steps" in (out / "benchmark.md").read_text()

    # A row more on one store and seed: only it is trained (1 step per point) and added to
    # the points, whose other rows stay as they were.
    before_points = {
        n: json.loads((out / "runs" / "gt" / "seed-0" / "curve" / f"steps-{n}.json").read_text())
        for n in (1, 2, 3)
    }
    steps.clear()
    args = [str(a) for a in _args(out, config, steps="1,2,3")]
    args[args.index("--rows") + 1] = ",".join((*ROWS, "tiny-sem-vel"))
    args[args.index("--seeds") + 1] = "1"
    more = run_cli(*args, "--semantics", "gt")
    assert more.exit_code == 0, more.output
    assert steps == Counter({"tiny-sem-vel": 3})
    for n in (1, 2, 3):
        point = json.loads(
            (out / "runs" / "gt" / "seed-0" / "curve" / f"steps-{n}.json").read_text()
        )
        assert list(point["runs"]) == [*ROWS, "tiny-sem-vel"]
        for row in ROWS:
            assert point["runs"][row] == before_points[n]["runs"][row]

    # --report-only trains nothing and tables what is done, here one of the rows.
    steps.clear()
    args = [str(a) for a in _args(out, config, steps="1,2,3")]
    args[args.index("--rows") + 1] = "tiny-both-vel"
    only = run_cli(*args, "--report-only")
    assert only.exit_code == 0, only.output
    assert not steps
    rows = json.loads((out / "benchmark-results.json").read_text())["rows"]
    assert {r["row"] for r in rows} == {"tiny-both-vel"}
    error_line(run_cli(*_args(tmp_path / "empty", config), "--report-only"), "holds no benchmark")

    # Other data options on the same folder: refused, nothing touched.
    before = (out / "benchmark.json").read_text()
    refused = run_cli(*_args(out, config, scenes=3))
    error_line(refused, str(out), "--scenes 2 -> 3", "another OUT")
    assert (out / "benchmark.json").read_text() == before


@pytest.mark.parametrize(
    ("option", "value", "fragment"),
    [
        ("--steps", "5,2", "--steps must be increasing"),
        ("--semantics", "none,camera", "--semantics must name distinct sources"),
        ("--rows", "tiny-nope", "unknown preset 'tiny-nope'"),
        ("--val-scenes", "2", "--val-scenes must be in [1, --scenes - 1]"),
    ],
)
def test_benchmark_refuses_bad_options(
    tmp_path: Path, option: str, value: str, fragment: str
) -> None:
    args = [str(a) for a in _args(tmp_path / "bench", small_config_file(tmp_path))]
    if option in args:
        args[args.index(option) + 1] = value
    else:
        args += [option, value]
    error_line(run_cli(*args), fragment)
    assert not (tmp_path / "bench").exists()
