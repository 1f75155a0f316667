"""Pictures and npz files of DOGM frames (``dogm filter``)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.filter.frames import STATE_NAMES, DogmFrame
from dogm_pipeline.render.colors import (
    MOTION_FULL_SCALE_MPS,
    RGB_STATES,
    dogm_rgb,
    motion_rgb,
    to_uint8,
)


def states_image(frame: DogmFrame) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB: R = unknown, G = dynamic, B = static, free black (paper Fig. 2;
    the colour code of :mod:`dogm_pipeline.render.colors`)."""
    st = frame.states
    index = {name: STATE_NAMES.index(name) for name in RGB_STATES}
    return to_uint8(dogm_rgb(st[index["unknown"]], st[index["dynamic"]], st[index["static"]]))


def velocity_image(
    frame: DogmFrame, *, full_speed_mps: float = MOTION_FULL_SCALE_MPS
) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB on the motion wheel of :mod:`dogm_pipeline.render.colors`: hue =
    direction in the image (channel 0 along columns, 1 along rows), white at rest, full
    colour from ``full_speed_mps``, brightness = the occupied mass (free cells black)."""
    st = frame.states
    occupied = st[STATE_NAMES.index("static")] + st[STATE_NAMES.index("dynamic")]
    rgb = motion_rgb(
        frame.velocity[0], frame.velocity[1], full_scale=full_speed_mps, weight=occupied
    )
    return to_uint8(rgb)


def write_frames(
    frames: Sequence[DogmFrame], out_dir: Path, *, config_json: str = ""
) -> list[Path]:
    """Write ``<k>_<sample>.npz`` and the two PNGs of every frame; returns the npz paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, fr in enumerate(frames):
        stem = f"{k:03d}_{fr.sample_token or fr.timestamp_us}"
        path = out_dir / f"{stem}.npz"
        np.savez_compressed(
            path,
            states=fr.states,
            velocity=fr.velocity,
            velocity_cov=fr.velocity_cov,
            velocity_valid=fr.velocity_valid,
            timestamp_us=np.int64(fr.timestamp_us),
            sample_token=np.str_(fr.sample_token),
            grid_pose_xy_yaw=np.array([fr.grid_pose.x_m, fr.grid_pose.y_m, fr.grid_pose.yaw_rad]),
            resolution_m=np.float64(fr.grid.resolution_m),
            size_cells=np.int64(fr.grid.size_cells),
            config_json=np.str_(config_json),
        )
        cv2.imwrite(
            str(out_dir / f"{stem}_states.png"), cv2.cvtColor(states_image(fr), cv2.COLOR_RGB2BGR)
        )
        cv2.imwrite(
            str(out_dir / f"{stem}_velocity.png"),
            cv2.cvtColor(velocity_image(fr), cv2.COLOR_RGB2BGR),
        )
        paths.append(path)
    (out_dir / "frames.json").write_text(
        json.dumps(
            [
                {"npz": p.name, "timestamp_us": f.timestamp_us, "sample_token": f.sample_token}
                for p, f in zip(paths, frames, strict=True)
            ],
            indent=1,
        )
    )
    return paths
