"""``dogm preprocess``, ``validate``, ``regen-flow`` and ``bench loader`` end to end (the
behaviours of preprocessing itself are tested in tests/preprocess/)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from data_schemas import v1
from tests.fixtures.cli import run_cli
from tests.fixtures.worlds import SYNTH_VERSION


def test_preprocess_json_summary(world: Path, config: Path, tmp_path: Path) -> None:
    out = tmp_path / "one.zarr"
    args = ["preprocess", world, "--version", SYNTH_VERSION, "--out", out, "--config", config]
    result = run_cli(*args, "--scenes", "synth-0002", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["store"] == str(out) and report["written"] == ["synth-0002"]
    assert report["failed"] == {} and report["seconds_per_scene_second"] > 0
    again = json.loads(run_cli(*args, "--scenes", "synth-0002", "--json").stdout)
    assert again["written"] == [] and list(again["skipped"]) == ["synth-0002"]


def test_validate_json_lists_every_problem(reference: Path, tmp_path: Path) -> None:
    ok = run_cli("validate", reference, "--json")
    assert ok.exit_code == 0 and json.loads(ok.stdout) == []
    copy = tmp_path / "copy.zarr"
    shutil.copytree(reference, copy)
    meta = copy / v1.WINDOWS_GROUP / "vehicle" / "zarr.json"
    doc = json.loads(meta.read_text())
    doc["attributes"]["units"] = "furlongs"
    meta.write_text(json.dumps(doc))
    bad = run_cli("validate", copy, "--json")
    assert bad.exit_code == 1
    problems = json.loads(bad.stdout)
    assert [p["location"] for p in problems] == ["windows/vehicle"]
    assert "furlongs" in problems[0]["message"]


def test_regen_flow_reports_what_it_did(reference: Path, world: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy.zarr"
    shutil.copytree(reference, copy)
    result = run_cli("regen-flow", copy, "--dataroot", world, "--version", SYNTH_VERSION)
    assert result.exit_code == 0, result.output
    assert "regenerated 6 windows of 2 scenes (centroid flow)" in " ".join(result.output.split())
    bad = run_cli(
        "regen-flow", copy, "--dataroot", world, "--version", SYNTH_VERSION, "--flow", "x"
    )
    assert bad.exit_code == 1 and "--flow must be centroid or rigid" in bad.output


def test_bench_loader_and_store_summary(reference: Path) -> None:
    from cli.store_cmd import print_store_summary

    args = ["bench", "loader", "--store", reference, "--epochs", "1", "--batch-size", "2"]
    result = run_cli(*args, "--workers", "0", "--workers", "1", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["windows_in_store"] == 6 and report["train_preset"] == "tiny"
    runs = report["runs"]
    # float32 and compact batches per worker count, then the compact loader feeding the step
    assert [(r["workers"], r["compact"], r["train_step"]) for r in runs] == [
        (0, False, False),
        (0, True, False),
        (1, False, False),
        (1, True, False),
        (0, True, True),
        (1, True, True),
    ]
    for r in runs:
        assert r["windows_read"] == 4 and r["windows_per_s"] > 0  # the first batch untimed
        assert (r["waiting_s"] is not None) == r["train_step"]
    assert runs[1]["bytes_per_window"] < 0.5 * runs[0]["bytes_per_window"]
    assert report["step_only_windows_per_s"] > 0
    table = run_cli(*args, "--workers", "0", "--train-preset", "none")
    assert table.exit_code == 0, table.output
    assert "compact" in table.stdout and "float32" in table.stdout
    assert "step alone" not in table.stdout
    summary = print_store_summary(reference)
    assert summary["windows_complete"] == 6 and summary["bytes_per_window"] > 0
    assert summary["semantics"] == "gt" and summary["flow_mode"] == "centroid"


def test_job_script_is_printed_and_nothing_runs(world: Path, tmp_path: Path) -> None:
    out = tmp_path / "never.zarr"
    args = ["preprocess", world, "--version", SYNTH_VERSION, "--out", out]
    job = ["--cluster", "slurm", "--cores", "4", "--memory", "16GiB", "--walltime", "01:00:00"]
    result = run_cli(*args, *job, "--queue", "cpu", "--job-script")
    assert result.exit_code == 0, result.output
    assert "#SBATCH --cpus-per-task=4" in result.stdout and "#SBATCH -p cpu" in result.stdout
    assert "distributed.cli.dask_worker" in result.stdout and not out.exists()
    regen = run_cli(
        "regen-flow", out, "--dataroot", world, "--version", SYNTH_VERSION, *job, "--job-script"
    )
    assert regen.exit_code == 0 and "#SBATCH --mem=16G" in regen.stdout  # the same options
    bad = run_cli(*args, "--job-script")
    assert bad.exit_code == 1 and "--job-script needs --cluster slurm or oar" in bad.output
    both = run_cli(*args, "--scheduler", "tcp://127.0.0.1:1", "--workers", "2")
    assert both.exit_code == 1 and "drop --workers" in both.output


def test_bench_preprocess_prints_every_stage(world: Path, config: Path) -> None:
    from dogm_pipeline.preprocess.clock import STAGES

    args: list[str | Path] = [
        "bench",
        "preprocess",
        "--dataroot",
        world,
        "--version",
        SYNTH_VERSION,
    ]
    args += ["--scene", "synth-0002", "--config", config, "--repeats", "1"]
    report = run_cli(*args, "--json")
    assert report.exit_code == 0, report.output
    doc = json.loads(report.stdout)
    assert doc["scene"] == "synth-0002" and doc["windows"] == 3 and doc["scene_seconds"] > 0
    assert list(doc["stages"]) == list(STAGES)
    assert doc["stages"]["filter_cycle"]["calls"] > 0 and doc["stages"]["write"]["calls"] > 0
    assert doc["total"]["wall_s"] == sum(s["wall_s"] for s in doc["stages"].values())
    # the kernels the first run loaded or compiled (none when this process ran them before)
    numba = doc["first_run"]["numba"]
    assert set(numba) == {
        "kernels",
        "loaded_from_cache",
        "compiled",
        "compiled_kernels",
        "cache_dirs",
    }
    assert numba["compiled"] == len(numba["compiled_kernels"]) or numba["compiled"] > 0
    assert doc["peak_rss_mb"] is None or doc["peak_rss_mb"] > 50  # None where /proc is not Linux's
    table = run_cli(*args)
    assert table.exit_code == 0, table.output
    for name in STAGES:
        assert name in table.stdout
    assert "total" in table.stdout and "first run in this process" in table.stdout
    assert "numba in the first run:" in table.stdout
    assert doc["peak_rss_mb"] is None or "peak resident memory of the last run" in table.stdout
    bad = run_cli("bench", "preprocess", "--dataroot", world)
    assert bad.exit_code == 1 and "give both --dataroot and --version" in bad.output
