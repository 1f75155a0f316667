"""What code wrote a store or a figure: the dogm-flow version and the git commit of the
checkout; for figures also the machine and the versions of the packages they depend on."""

from __future__ import annotations

import platform
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

#: the installed packages whose version can move a figure of the filter, the stores or the
#: predictor (the accuracy figures of eval-filter moved between two VMs and installs,
#: docs/filter.md "Reading the figures")
FIGURE_PACKAGES = (
    "numpy", "numba", "llvmlite", "scipy", "nuscenes-devkit", "pyquaternion", "zarr",
    "numcodecs", "opencv-python-headless", "torch",
)  # fmt: skip


def code_version() -> str:
    """dogm-flow version and the git commit of this checkout (when known), e.g. ``0.1.0+ab12cd3``."""
    try:
        v = version("dogm-flow")
    except PackageNotFoundError:
        v = "unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{v}+{commit}" if commit else v


def _cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo; else what the platform module says)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def environment() -> dict[str, Any]:
    """Where a figure was made: ``code`` (:func:`code_version`), ``python``, ``machine``
    (architecture), ``cpu`` (model name), ``simd`` (numpy's widest SIMD extension found:
    AVX512F, AVX2, ...) and ``packages``, the version of each of :data:`FIGURE_PACKAGES`
    (None when not installed)."""
    try:
        from numpy.core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy 2 moved it
        features = {}
    simd = next((f for f in ("AVX512F", "AVX2", "AVX", "SSE42") if features.get(f)), "baseline")
    packages: dict[str, str | None] = {}
    for name in FIGURE_PACKAGES:
        try:
            packages[name] = version(name)
        except PackageNotFoundError:
            packages[name] = None
    return {
        "code": code_version(),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "simd": simd,
        "packages": packages,
    }
