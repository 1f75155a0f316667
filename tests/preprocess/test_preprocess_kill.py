"""dogm preprocess survives a SIGKILL of the client: at random moments in process, and in the
middle of a run on its local Dask workers. A rerun gives arrays identical to an uninterrupted
single-process run (the ``reference`` store). The SIGKILL of a worker is tested in
test_preprocess_dask.py, on the cluster that module starts."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil

from tests.fixtures.cli import run_cli
from tests.fixtures.processes import end_processes, read_until, start_dogm
from tests.fixtures.stores import assert_same_arrays
from tests.fixtures.worlds import SYNTH_VERSION


def _newest_write(root: Path) -> float:
    """Latest modification time of any file or folder under ``root`` (0 when absent)."""
    newest = 0.0
    for dirpath, dirnames, filenames in os.walk(root):
        for name in (*dirnames, *filenames):
            try:
                newest = max(newest, os.stat(os.path.join(dirpath, name)).st_mtime)
            except FileNotFoundError:  # renamed or removed by the run meanwhile
                pass
    return newest


def test_sigkill_at_random_moments_then_rerun_gives_identical_arrays(
    reference: Path, world: Path, config: Path, tmp_path: Path
) -> None:
    out = tmp_path / "killed.zarr"
    cmd = [
        sys.executable,
        "-c",
        "from cli.app import app; app()",
        "preprocess",
        str(world),
        "--version",
        SYNTH_VERSION,
        "--out",
        str(out),
        "--config",
        str(config),
    ]
    rng = np.random.default_rng(11)
    kills = 0
    for _ in range(3):
        started = time.time()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # wait until this run writes (store metadata, window chunks, a staged scene), then
        # let it go on for a random moment before the kill
        while proc.poll() is None and _newest_write(out) < started:
            time.sleep(0.02)
        time.sleep(float(rng.uniform(0.0, 1.5)))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.wait()
    assert kills >= 1
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    assert run_cli("validate", out).exit_code == 0
    assert_same_arrays(reference, out)


def _preprocess_args(world: Path, config: Path, out: Path, *extra: str) -> list[str | Path]:
    return [
        "preprocess",
        world,
        "--version",
        SYNTH_VERSION,
        "--out",
        out,
        "--config",
        config,
        *extra,
    ]


def test_client_killed_mid_run_then_rerun_gives_identical_arrays(
    reference: Path, world: Path, config: Path, tmp_path: Path
) -> None:
    out = tmp_path / "client_killed.zarr"
    proc = start_dogm(*_preprocess_args(world, config, out, "--workers", "2"))
    try:
        read_until(proc, " started on tcp://")
        workers = psutil.Process(proc.pid).children(recursive=True)
        time.sleep(float(np.random.default_rng(5).uniform(0.0, 1.0)))
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # its workers notice the lost parent and exit by themselves (none left to write into
    # the rerun's store)
    assert end_processes(workers) == []
    result = run_cli(*_preprocess_args(world, config, out))
    assert result.exit_code == 0, result.output
    assert run_cli("validate", out).exit_code == 0
    assert_same_arrays(reference, out)
