"""Evaluation of a camera model: vehicle IoU the LSS way (logit > 0, intersection and union
summed over the split), by distance band, and pictures of keyframes (the six images beside
the predicted and the true BEV)."""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn
from torch.utils.data import DataLoader

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.semantics.camera.config import CameraRunConfig, check_min_visibility
from dogm_pipeline.semantics.camera.data import (
    IMAGE_MEAN,
    IMAGE_STD,
    CameraKeyframes,
    collate_keyframes,
)
from dogm_pipeline.semantics.camera.metrics import IouCounter
from dogm_pipeline.semantics.camera.runs import load_camera_run
from dogm_pipeline.sensors import CAMERA_CHANNELS, NuScenesReader
from predictor.engine import resolve_device

#: How the six images are laid out in a picture: front row left to right, then back row.
PICTURE_LAYOUT: tuple[tuple[str, ...], ...] = (
    ("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT"),
    ("CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT"),
)


@dataclass(frozen=True, kw_only=True)
class EvalConfig:
    """Evaluation settings.

    Attributes:
        batch_size: keyframes per forward pass.
        device: ``auto``, ``cpu`` or ``cuda[:i]``.
        max_keyframes: evaluate only the first N keyframes of the split.
        pictures: keyframes drawn as pictures (the first ones of the split).
        min_visibility: score against targets of this visibility convention
            (``CameraRunConfig.min_visibility``) instead of the run's own (None).
    """

    batch_size: int = 4
    device: str = "auto"
    max_keyframes: int | None = None
    pictures: int = 0
    min_visibility: int | None = None

    def __post_init__(self) -> None:
        if self.batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1, got {self.batch_size}")
        if self.min_visibility is not None:
            check_min_visibility(self.min_visibility)
        if self.max_keyframes is not None and self.max_keyframes < 1:
            raise ConfigError(f"max_keyframes must be >= 1, got {self.max_keyframes}")
        if self.pictures < 0:
            raise ConfigError(f"pictures must be >= 0, got {self.pictures}")


def _denormalise(image: torch.Tensor) -> NDArray[np.uint8]:
    """(3, H, W) normalised -> (H, W, 3) uint8 RGB."""
    x = image.float().cpu().numpy().transpose(1, 2, 0) * IMAGE_STD + IMAGE_MEAN
    return np.clip(x * 255.0, 0, 255).astype(np.uint8)


def _bev_rgb(prob: NDArray[np.float32], size_px: int) -> NDArray[np.uint8]:
    grey = np.clip(prob * 255.0, 0, 255).astype(np.uint8)
    rgb = np.repeat(grey[..., None], 3, axis=-1)
    c = rgb.shape[0] // 2
    rgb[c - 1 : c + 1, c - 1 : c + 1] = (255, 0, 0)  # the ego, facing up
    return np.asarray(
        cv2.resize(rgb, (size_px, size_px), interpolation=cv2.INTER_NEAREST), dtype=np.uint8
    )


def keyframe_picture(
    images: torch.Tensor, logits: torch.Tensor, target: torch.Tensor
) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB: the six network inputs (front row, back row) beside the predicted
    probability and the true BEV (ego at the centre, facing up, right is the ego's right).

    Args:
        images: (6, 3, h, w) normalised inputs in CAMERA_CHANNELS order.
        logits, target: (1, cells, cells).
    """
    tiles = {ch: _denormalise(images[i]) for i, ch in enumerate(CAMERA_CHANNELS)}
    rows = [np.concatenate([tiles[ch] for ch in row], axis=1) for row in PICTURE_LAYOUT]
    cams = np.concatenate(rows, axis=0)
    size = cams.shape[0]
    pred = _bev_rgb(torch.sigmoid(logits[0].float()).cpu().numpy(), size)
    true = _bev_rgb(target[0].float().cpu().numpy(), size)
    gap = np.full((size, 4, 3), 255, np.uint8)
    return np.concatenate([cams, gap, pred, gap, true], axis=1)


@torch.no_grad()
def evaluate_camera(
    model: nn.Module,
    run: CameraRunConfig,
    dataset: CameraKeyframes,
    config: EvalConfig,
    *,
    split: str | None,
    pictures_dir: Path | None = None,
) -> dict[str, Any]:
    """IoU of ``model`` on ``dataset`` (all six cameras, the evaluation transform).

    Returns:
        ``iou``, ``bands`` {"0-20 m": iou, ...}, ``intersection``, ``union``, ``keyframes``,
        ``split``, ``visibility``, ``two_wheelers_as_vehicles``, ``pictures`` (paths).
    """
    device = resolve_device(config.device)
    model = model.to(device).eval()
    n = len(dataset) if config.max_keyframes is None else min(len(dataset), config.max_keyframes)
    if n < 1:
        raise ConfigError(f"split {split!r} has no keyframes to evaluate on")
    idx = list(range(n))
    loader = DataLoader(
        dataset,
        batch_sampler=[idx[i : i + config.batch_size] for i in range(0, n, config.batch_size)],
        collate_fn=collate_keyframes,
    )
    counter = IouCounter(run.model.bev)
    pictures: list[str] = []
    for batch_cpu in loader:
        batch = batch_cpu.to(device)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=device.type == "cuda"):
            logits = model(*batch.geometry()).float()
        counter.add(logits, batch.target)
        if pictures_dir is not None:
            for j in range(logits.shape[0]):
                if len(pictures) >= config.pictures:
                    break
                path = Path(pictures_dir) / f"keyframe_{int(batch.index[j]):05d}.png"
                path.parent.mkdir(parents=True, exist_ok=True)
                picture = keyframe_picture(batch.images[j], logits[j], batch.target[j])
                cv2.imwrite(str(path), picture[..., ::-1])
                pictures.append(str(path))
    return {
        **counter.result(),
        "split": split,
        "visibility": run.visibility_convention(),
        "two_wheelers_as_vehicles": run.ground_truth.include_two_wheelers,
        "pictures": pictures,
    }


def evaluate_run(
    run_dir: Path,
    reader: NuScenesReader,
    config: EvalConfig,
    *,
    split: str | None = "val",
    pictures_dir: Path | None = None,
) -> dict[str, Any]:
    """:func:`evaluate_camera` of a run directory on one split of a dataroot (None: all)."""
    run, model, state = load_camera_run(run_dir)
    if config.min_visibility is not None:
        run = dataclasses.replace(run, min_visibility=config.min_visibility)
    dataset = CameraKeyframes(reader, run, splits=None if split is None else [split])
    report = evaluate_camera(model, run, dataset, config, split=split, pictures_dir=pictures_dir)
    return {
        "run": str(run_dir),
        "preset": run.preset,
        "steps": int(state["step"]),
        "dataroot": str(reader.dataroot),
        "version": reader.version,
        "eval_config": asdict(config),
        **report,
    }


def evaluate_on_dataroot(
    run_dir: Path,
    dataroot: Path,
    version: str,
    config: EvalConfig,
    *,
    split: str | None = "val",
    pictures_dir: Path | None = None,
) -> dict[str, Any]:
    """:func:`evaluate_run` on a dataroot (read through the devkit)."""
    return evaluate_run(
        run_dir, NuScenesReader(dataroot, version), config, split=split, pictures_dir=pictures_dir
    )
