"""dogm preprocess survives SIGKILL at random moments and runs scenes in parallel processes:
both give arrays identical to an uninterrupted single-process run."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from preprocess_helpers import SYNTH_VERSION, assert_same_arrays, run_cli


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
    t0 = time.perf_counter()
    subprocess.run(cmd + ["--overwrite"], check=True, capture_output=True, timeout=300)
    full_s = time.perf_counter() - t0
    shutil.rmtree(out)
    rng = np.random.default_rng(11)
    kills = 0
    for _ in range(3):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            proc.wait(timeout=float(rng.uniform(0.3, 1.0) * full_s))
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            kills += 1
    assert kills >= 1
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    assert run_cli("validate", out).exit_code == 0
    assert_same_arrays(reference, out)
