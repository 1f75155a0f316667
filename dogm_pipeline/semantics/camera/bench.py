"""``dogm bench lss``: training keyframes/s and inference ms per keyframe (six cameras) of
each preset, the two splats timed on the preset's frustum, and, given a dataroot, the
training data pipeline (read, decode, augment, targets) per process.

The model's inputs are random images with the nuScenes rig's calibration (the synthetic
rig's copy of it), so that the frustum lands where real keyframes put it; the model is what
is timed. The data pipeline is timed on the dataroot's keyframes, in process: one
DataLoader worker delivers about that rate, so the model's rate over it is the number of
``--workers`` that keeps the model fed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.semantics.camera.augment import eval_transform
from dogm_pipeline.semantics.camera.config import CameraRunConfig
from dogm_pipeline.semantics.camera.data import CameraBatch, CameraKeyframes
from dogm_pipeline.semantics.camera.geometry import ego_points
from dogm_pipeline.semantics.camera.network import LiftSplatShoot
from dogm_pipeline.semantics.camera.splat import cell_ranks, splat_cumsum, splat_index_add
from dogm_pipeline.semantics.camera.training import CameraTask
from dogm_pipeline.sensors import NuScenesReader
from predictor.engine import resolve_device


@dataclass(frozen=True, kw_only=True)
class BenchLssConfig:
    """Benchmark settings.

    Attributes:
        train_steps: timed training steps (after ``warmup_steps``).
        inference_keyframes: timed single-keyframe inferences (after one warm-up).
        batch_size: training batch (None: the preset's).
        device: ``auto``, ``cpu`` or ``cuda[:i]``.
        dataroot, version: time the training data pipeline on this dataroot too (None:
            the model only).
        data_keyframes: timed training samples of the data pipeline (after one warm-up).
    """

    train_steps: int = 3
    warmup_steps: int = 1
    inference_keyframes: int = 3
    batch_size: int | None = None
    device: str = "auto"
    dataroot: Path | None = None
    version: str = ""
    data_keyframes: int = 8

    def __post_init__(self) -> None:
        if self.train_steps < 1 or self.inference_keyframes < 1 or self.warmup_steps < 0:
            raise ConfigError("train_steps and inference_keyframes must be >= 1, warm-up >= 0")
        if self.data_keyframes < 1:
            raise ConfigError(f"data_keyframes must be >= 1, got {self.data_keyframes}")
        if self.dataroot is not None and not self.version:
            raise ConfigError("timing the data pipeline of a dataroot needs its --version")


def rig_batch(
    run: CameraRunConfig, batch_size: int, cameras: int = 6, seed: int = 0
) -> CameraBatch:
    """Random images with the rig's calibration (1600 x 900 intrinsics, ego extrinsics)."""
    from dogm_pipeline.synthetic import rig

    g = torch.Generator().manual_seed(seed)
    lift = run.model.lift
    cams = rig.CAMERAS[:cameras]
    size = (rig.IMAGE_WIDTH_PX, rig.IMAGE_HEIGHT_PX)
    post = eval_transform(size, lift, run.augment).input_from_image()
    cells = run.model.bev.cells

    def stack(mats: list[Any]) -> torch.Tensor:
        t = torch.tensor([m for m in mats], dtype=torch.float32)
        return t[None].repeat(batch_size, *([1] * t.ndim))

    return CameraBatch(
        images=torch.randn(
            batch_size, len(cams), 3, lift.image_height_px, lift.image_width_px, generator=g
        ),
        input_from_image=stack([post.tolist()] * len(cams)),
        intrinsics=stack([c.intrinsic_scaled(1.0).tolist() for c in cams]),
        ego_from_camera=stack([c.ego_from_sensor().tolist() for c in cams]),
        target=(torch.rand(batch_size, 1, cells, cells, generator=g) > 0.95).float(),
        index=torch.arange(batch_size),
        depth=torch.randint(
            0, lift.depth_bins, (batch_size, len(cams), *lift.feature_shape), generator=g
        ),
    )


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _peak_rss_mb() -> float:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024.0 * 1024.0) if sys.platform == "darwin" else rss / 1024.0


def bench_splat(run: CameraRunConfig, device: torch.device, repeats: int = 3) -> dict[str, float]:
    """Forward + backward seconds of each splat on one keyframe's frustum of ``run``."""
    batch = rig_batch(run, 1).to(device)
    model = LiftSplatShoot(run.model).to(device)
    points = ego_points(
        model.frustum, batch.input_from_image, batch.intrinsics, batch.ego_from_camera
    ).reshape(1, -1, 3)
    ranks, inside = cell_ranks(points, run.model.bev)
    ranks = ranks[inside]
    feats = torch.randn(len(ranks), run.model.lift.context_channels, device=device)
    out: dict[str, float] = {"points": float(len(ranks))}
    for name, pool in (("cumsum", splat_cumsum), ("index_add", splat_index_add)):
        times = []
        for _ in range(repeats + 1):
            f = feats.clone().requires_grad_(True)
            _sync(device)
            t0 = time.perf_counter()
            pool(f, ranks, run.model.bev.cells**2).sum().backward()
            _sync(device)
            times.append(time.perf_counter() - t0)
        out[f"{name}_ms"] = 1e3 * min(times[1:])
    return out


@functools.lru_cache(maxsize=1)
def _reader(dataroot: Path, version: str) -> NuScenesReader:
    """The dataroot's reader, opened once for every preset timed (the devkit loads all the
    tables of a version: tens of seconds on trainval)."""
    return NuScenesReader(dataroot, version)


def bench_data(run: CameraRunConfig, config: BenchLssConfig) -> dict[str, Any]:
    """Training samples per second of the data pipeline (the dataroot's first keyframes,
    augmented, with their targets), in this process, after one warm-up sample (which
    reads the scene's records)."""
    assert config.dataroot is not None
    reader = _reader(config.dataroot, config.version)
    data = CameraKeyframes(reader, run, augment=True, max_keyframes=config.data_keyframes + 1)
    if len(data) < 2:
        raise ConfigError(f"{config.dataroot} has {len(data)} keyframes; timing needs >= 2")
    data[0]
    t0 = time.perf_counter()
    for i in range(1, len(data)):
        data[i]
    elapsed = time.perf_counter() - t0
    return {"keyframes": len(data) - 1, "keyframes_per_s": (len(data) - 1) / elapsed}


def bench_lss(run: CameraRunConfig, config: BenchLssConfig) -> dict[str, Any]:
    """Time training steps and single-keyframe inference of ``run`` (and its data
    pipeline with ``config.dataroot``).

    Returns:
        preset, device, batch_size, parameters, train_keyframes_per_s, train_s_per_step,
        inference_ms_per_keyframe, splat timings, peak memory, torch threads; ``data``:
        None, or keyframes, keyframes_per_s of the data pipeline and workers_to_feed (the
        DataLoader workers whose rate reaches the training step's).
    """
    device = resolve_device(config.device)
    if config.batch_size is not None:
        run = run.with_batch_size(config.batch_size)
    torch.manual_seed(0)
    task = CameraTask(run)
    model = task.build_model().to(device).train()
    optimizer = task.build_optimizer(model)
    batch = rig_batch(run, run.optim.batch_size, cameras=run.augment.cameras_kept).to(device)
    use_amp = device.type == "cuda"
    if use_amp:
        torch.cuda.reset_peak_memory_stats(device)

    def step() -> None:
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
            logits = task.forward(model, batch)
        terms = task.loss(logits, batch)
        optimizer.zero_grad(set_to_none=True)
        terms.total.backward()
        optimizer.step()

    for _ in range(config.warmup_steps):
        step()
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(config.train_steps):
        step()
    _sync(device)
    train_s = (time.perf_counter() - t0) / config.train_steps

    model.eval()
    one = rig_batch(run, 1).to(device)
    times = []
    with torch.no_grad():
        for _ in range(config.inference_keyframes + 1):
            _sync(device)
            t0 = time.perf_counter()
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
                model(*one.geometry())
            _sync(device)
            times.append(time.perf_counter() - t0)
    infer = sorted(times[1:])[len(times[1:]) // 2]
    data = None
    if config.dataroot is not None:
        data = bench_data(run, config)
        data["workers_to_feed"] = math.ceil(
            run.optim.batch_size / train_s / data["keyframes_per_s"]
        )
    return {
        "preset": run.preset,
        "device": str(device) if device.type == "cpu" else torch.cuda.get_device_name(device),
        "torch_threads": torch.get_num_threads(),
        "batch_size": run.optim.batch_size,
        "parameters": sum(p.numel() for p in model.parameters()),
        "splat_default": run.model.splat,
        "train_s_per_step": train_s,
        "train_keyframes_per_s": run.optim.batch_size / train_s,
        "inference_ms_per_keyframe": 1e3 * infer,
        "splat": bench_splat(dataclasses.replace(run), device),
        "peak_rss_mb": _peak_rss_mb(),
        "peak_cuda_mb": torch.cuda.max_memory_allocated(device) / 2**20 if use_amp else None,
        "bf16_autocast": use_amp,
        "data": data,
    }
