"""The numba kernels are cached on disk: a second process loads them and compiles nothing."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_PROBE = """
import json
import numpy as np
from dogm_pipeline.geometry import GridSpec
from dogm_pipeline.ground_truth import FlatBoxes, rasterize_footprints
from dogm_pipeline.preprocess.numba_cache import counts_since, kernel_cache_counts
before = kernel_cache_counts()
boxes = FlatBoxes(center_m=np.zeros((1, 2)), yaw_rad=np.zeros(1), length_m=np.ones(1),
                  width_m=np.ones(1), velocity_mps=np.zeros((1, 2)), instance_tokens=("a",))
rasterize_footprints(boxes, GridSpec(size_cells=8, resolution_m=0.5), 2)
print(json.dumps(counts_since(before, kernel_cache_counts())))
"""


def _is_jit(node: ast.expr) -> ast.Call | None:
    """The decorator call ``numba.njit(...)`` / ``njit(...)`` / ``numba.jit(...)``, else None."""
    if isinstance(node, ast.Call):
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
        if name in ("njit", "jit"):
            return node
    if isinstance(node, ast.Attribute | ast.Name):
        name = node.attr if isinstance(node, ast.Attribute) else node.id
        if name in ("njit", "jit"):
            raise AssertionError("a bare @njit / @jit decorator has no cache=True")
    return None


def test_every_kernel_of_the_code_is_cached_on_disk() -> None:
    kernels = 0
    for package in ("dogm_pipeline", "predictor"):
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if not isinstance(node, ast.FunctionDef):
                    continue
                for deco in node.decorator_list:
                    call = _is_jit(deco)
                    if call is None:
                        continue
                    kernels += 1
                    cache = [k for k in call.keywords if k.arg == "cache"]
                    assert cache and isinstance(cache[0].value, ast.Constant), (path, node.name)
                    assert cache[0].value.value is True, f"{path}: {node.name} without cache=True"
    assert kernels >= 20  # the filter, sensor model, resampling and ground-truth kernels


def test_a_second_process_compiles_nothing(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(ROOT)}

    def probe() -> dict[str, object]:
        run = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True
        )
        return dict(json.loads(run.stdout.strip().splitlines()[-1]))

    first, second = probe(), probe()
    assert first["compiled"] == 1 and first["loaded_from_cache"] == 0, first
    assert second["compiled"] == 0 and second["loaded_from_cache"] == 1, second
    assert first["compiled_kernels"] == ["dogm_pipeline.ground_truth.raster._footprint_kernel"]
    dirs = second["cache_dirs"]
    assert isinstance(dirs, list) and len(dirs) == 1
    assert str(dirs[0]).startswith(str(tmp_path / "cache"))
