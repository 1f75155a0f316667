"""Same seed, bit-identical output with 1 and 2 numba threads (separate processes)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).with_name("filter_determinism_script.py")
ROOT = Path(__file__).resolve().parents[2]


def _digest(threads: int, motion_model: str) -> str:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, str(SCRIPT), motion_model],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    n, digest, moved = out.stdout.split()
    assert int(n) == threads
    assert int(moved) > 0  # the refutation fired (and the manoeuvre noise with it)
    return digest


@pytest.mark.parametrize("motion_model", ["cv", "ca"])
def test_bit_identical_across_thread_counts(motion_model):
    assert _digest(1, motion_model) == _digest(2, motion_model)
