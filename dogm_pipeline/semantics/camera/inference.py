"""Batched, gradient-free inference of a camera model on keyframes: the vehicle probability
on the BEV grid of each keyframe's flat ego pose."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from dogm_pipeline.errors import DataRootError
from dogm_pipeline.semantics.camera.augment import eval_transform
from dogm_pipeline.semantics.camera.config import CameraRunConfig
from dogm_pipeline.semantics.camera.data import camera_inputs
from dogm_pipeline.sensors import CAMERA_CHANNELS, NuScenesReader
from dogm_pipeline.sensors.records import Keyframe


def keyframe_inputs(
    reader: NuScenesReader, keyframe: Keyframe, run: CameraRunConfig
) -> dict[str, NDArray[np.float32]]:
    """The six cameras of a keyframe as network inputs (evaluation transform)."""
    cams = reader.cameras(keyframe.sample_token)
    if len(cams) != len(CAMERA_CHANNELS):
        raise DataRootError(
            f"sample {keyframe.sample_token} has {len(cams)} of the {len(CAMERA_CHANNELS)} "
            "cameras; the camera model needs all six (was the world written --no-cameras?)"
        )
    lift, aug = run.model.lift, run.augment
    transforms = [eval_transform((c.width_px, c.height_px), lift, aug) for c in cams]
    return camera_inputs([reader.load_image(c) for c in cams], cams, keyframe, transforms)


@torch.no_grad()
def predict_keyframes(
    model: nn.Module,
    run: CameraRunConfig,
    reader: NuScenesReader,
    keyframes: Sequence[Keyframe],
    *,
    device: torch.device,
    batch_size: int = 4,
) -> NDArray[np.float32]:
    """(K, cells, cells) float32 vehicle probabilities of the keyframes on their BEV grids."""
    out: list[NDArray[np.float32]] = []
    for start in range(0, len(keyframes), batch_size):
        chunk = [keyframe_inputs(reader, k, run) for k in keyframes[start : start + batch_size]]
        args = [
            torch.from_numpy(np.stack([c[name] for c in chunk])).to(device)
            for name in ("images", "input_from_image", "intrinsics", "ego_from_camera")
        ]
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=device.type == "cuda"):
            logits = model(*args)
        out.append(torch.sigmoid(logits.float())[:, 0].cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, *run.model.bev.grid.shape), np.float32)
