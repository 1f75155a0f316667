"""Hand-made scene and window arrays for the storage tests (no filter, no dataroot)."""

from __future__ import annotations

import numpy as np

from data_schemas import v1
from dogm_pipeline.preprocess import PreprocessConfig
from dogm_pipeline.storage import SceneArrays, WindowArrays


def obj(values: list[str]) -> np.ndarray:
    out = np.empty(len(values), dtype=object)
    out[:] = values
    return out


def make_window(seed: int) -> WindowArrays:
    rng = np.random.default_rng(seed)
    raw = rng.random((3, 3, 240, 240)) + 0.01
    states = raw / raw.sum(0, keepdims=True)
    inputs = np.zeros((3, 6, 240, 240), np.float32)
    inputs[:, 0], inputs[:, 1], inputs[:, 2] = states[0], states[1] * 0.5, states[2] * 0.5
    inputs[:, 3:5] = rng.normal(0, 2, (3, 2, 240, 240))
    vehicle = np.zeros((5, 240, 240), np.float32)
    instance = np.zeros((5, 240, 240), np.int32)
    flow = np.zeros((4, 2, 240, 240), np.float32)
    valid = np.zeros((4, 240, 240), bool)
    for k in range(5):
        r = 100 + 3 * k
        vehicle[k, r : r + 8, 50:70] = 1.0
        instance[k, r : r + 8, 50:70] = 1
        if k:
            flow[k - 1, 1, r : r + 8, 50:70] = -3.0
            valid[k - 1, r : r + 8, 50:70] = True
    tokens = obj(["", "inst-a"] + [""] * 254)
    dynamic = np.zeros(256, bool)
    dynamic[1] = True
    return WindowArrays(
        inputs=inputs,
        vehicle=vehicle,
        flow=flow,
        flow_valid=valid,
        instance=instance,
        instance_dynamic=dynamic,
        instance_token=tokens,
        sample_token=obj([f"s{seed}-{i}" for i in range(7)]),
        timestamp_us=np.arange(7, dtype=np.int64) * 500_000,
        frame_pose=np.zeros((7, 3)),
    )


def make_scene(keyframes: int, size: int = 32) -> SceneArrays:
    states = np.full((keyframes, 4, size, size), 0.25, np.float32)
    return SceneArrays(
        states=states,
        velocity=np.zeros((keyframes, 2, size, size), np.float32),
        velocity_cov=np.zeros((keyframes, 3, size, size), np.float32),
        velocity_valid=np.zeros((keyframes, size, size), bool),
        vehicle=np.zeros((keyframes, size, size), np.float32),
        instance=np.zeros((keyframes, size, size), np.int32),
        instance_token=obj(["inst-a"]),
        grid_pose=np.zeros((keyframes, 3)),
        ego_pose=np.zeros((keyframes, 3)),
        timestamp_us=np.arange(keyframes, dtype=np.int64),
        sample_token=obj([f"tok{i}" for i in range(keyframes)]),
        attributes={
            "grid_size_cells": size,
            "grid_resolution_m": 0.1,
            "lidar_rate": "keyframes",
            "num_lidar_sweeps": keyframes,
        },
    )


def plans(*keyframes: int) -> list[v1.SceneEntry]:
    out, start = [], 0
    for i, k in enumerate(keyframes):
        n = max(0, k - 6)
        out.append(
            v1.SceneEntry(
                name=f"scene-{i:04d}",
                split="train" if i % 2 == 0 else "val",
                keyframes=k,
                window_start=start,
                window_stop=start + n,
            )
        )
        start += n
    return out


ATTRS = {
    "config": PreprocessConfig().to_dict(),
    "source": {"dataroot": "/x", "version": "v1.0-test"},
    "code_version": "test",
}
