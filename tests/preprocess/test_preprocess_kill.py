"""dogm preprocess survives SIGKILL at random moments and runs scenes in parallel processes:
both give arrays identical to an uninterrupted single-process run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from tests.fixtures.cli import run_cli
from tests.fixtures.stores import assert_same_arrays
from tests.fixtures.worlds import SYNTH_VERSION


def test_two_workers_give_the_same_store(
    reference: Path, world: Path, config: Path, tmp_path: Path
) -> None:
    out = tmp_path / "w2.zarr"
    result = run_cli(
        "preprocess",
        world,
        "--version",
        SYNTH_VERSION,
        "--out",
        out,
        "--config",
        config,
        "--workers",
        "2",
    )
    assert result.exit_code == 0, result.output
    assert_same_arrays(reference, out)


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
