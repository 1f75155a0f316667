"""Run a small filter and print a digest of its state (for the thread-count determinism test)."""

from __future__ import annotations

import hashlib
import math
import sys

import numba
import numpy as np

from dogm_pipeline.filter import FilterConfig, ParticleFilter, frame_from_filter
from dogm_pipeline.filter.perfect_sensor import perfect_measurement


def main(motion_model: str) -> None:
    cfg = FilterConfig.small(
        size_cells=128, num_persistent=60_000, num_birth=6_000, seed=11, motion_model=motion_model
    )
    pf = ParticleFilter(cfg)
    digest = hashlib.sha256()
    moved = 0
    for k in range(12):
        t = 0.05 * k
        ego = (8.0 * t, 0.5 * t)
        boxes = np.array([[3 + 10 * t * math.cos(0.3), -4 + 10 * t * math.sin(0.3), 0.3, 4.5, 2.0],
                          [6.0, 6.0, 0.2, 4.5, 2.0]])  # fmt: skip
        pf.place_grid(*ego)
        pose = pf.grid_pose()
        z_occ, z_free = perfect_measurement(cfg.grid, (pose.x_m, pose.y_m), boxes)
        pf.step(z_occ, z_free, int(t * 1e6))
        moved += pf.refuter.moved if pf.refuter is not None else 0
        fr = frame_from_filter(pf, int(t * 1e6), "")
        state = (*pf.particles(), *pf.accelerations(), pf.m_occ, pf.m_free)
        for a in (*state, fr.states, fr.velocity, fr.velocity_cov):
            digest.update(np.ascontiguousarray(a).tobytes())
    # the refutation and the manoeuvre noise must be part of what is compared
    print(numba.get_num_threads(), digest.hexdigest(), moved)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "cv")
