"""The cost of writing one synthetic scene (``dogm bench synth``)."""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from dogm_pipeline.synthetic import TRUTH_DIR, VERSION, SynthConfig, write_world


def bench_synth(config: SynthConfig) -> dict[str, Any]:
    """Write the world of ``config`` into a temporary folder and measure it.

    Returns:
        wall_s, cpu_s (this process), sweeps, points_min / points_mean / points_max per sweep,
        images, objects, annotations and written_mb.
    """
    with tempfile.TemporaryDirectory(prefix="dogm-bench-synth-") as tmp:
        out = Path(tmp)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        names = write_world(out, config)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        with np.load(out / TRUTH_DIR / f"{names[0]}.npz") as truth:
            points = truth["lidar_points_per_sweep"]
            num_objects = len(truth["object_category"])
        records = json.loads((out / VERSION / "sample_data.json").read_text())
        annotations = json.loads((out / VERSION / "sample_annotation.json").read_text())
        size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "sweeps": int(len(points)),
        "points_min": int(points.min()),
        "points_mean": float(points.mean()),
        "points_max": int(points.max()),
        "images": sum(1 for r in records if r["fileformat"] == "jpg"),
        "objects": int(num_objects),
        "annotations": len(annotations),
        "written_mb": size / 1e6,
    }
