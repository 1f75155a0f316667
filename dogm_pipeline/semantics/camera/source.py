"""The ``lss`` semantics source: a trained camera model's BEV, computed once per keyframe
(batched, no grad) and moved into each window's frame with the allo-centric resampler.

A keyframe sits in up to three windows as an input; its BEV lives in its own flat ego frame
and is resampled into each window's frame (the present's flat pose), like the DOGMs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from dogm_pipeline.allocentric import resample_probability
from dogm_pipeline.errors import ConfigError
from dogm_pipeline.geometry import FlatPose, GridSpec
from dogm_pipeline.ground_truth import ego_flat_pose
from dogm_pipeline.semantics import SemanticsContext, SemanticsModelRecord
from dogm_pipeline.semantics.camera.config import CameraRunConfig
from dogm_pipeline.semantics.camera.inference import predict_keyframes
from dogm_pipeline.semantics.camera.runs import load_camera_run
from dogm_pipeline.sensors import NuScenesReader
from dogm_pipeline.sensors.records import SceneRecord
from predictor.engine import resolve_device
from predictor.engine.checkpoint import checkpoint_path, file_sha256

#: Lattice points per output cell side when a BEV is resampled into a window frame.
RESAMPLE_SAMPLES_PER_SIDE = 2

_MODELS: dict[tuple[str, str, str], tuple[CameraRunConfig, torch.nn.Module]] = {}
_READERS: dict[tuple[str, str], NuScenesReader] = {}


def _model(record: SemanticsModelRecord, device: torch.device) -> tuple[CameraRunConfig, Any]:
    key = (record.run_dir, record.checkpoint_sha256, str(device))
    if key not in _MODELS:
        path = checkpoint_path(Path(record.run_dir))
        found = file_sha256(path) if path.is_file() else "absent"
        if found != record.checkpoint_sha256:
            raise ConfigError(
                f"the camera model {path} is not the one the store records (sha256 "
                f"{record.checkpoint_sha256[:12]}..., found {found[:12]}...); pass "
                "--semantics-model again with --overwrite to remake the store"
            )
        run, model, _ = load_camera_run(Path(record.run_dir))
        _MODELS[key] = (run, model.to(device).eval())
    return _MODELS[key]


def _reader(dataroot: Path, version: str) -> NuScenesReader:
    key = (str(dataroot), version)
    if key not in _READERS:
        _READERS[key] = NuScenesReader(dataroot, version)
    return _READERS[key]


@dataclass
class CameraSemantics:
    """Vehicle semantics from the cameras, one BEV per keyframe, cached per scene."""

    run: CameraRunConfig
    model: torch.nn.Module
    reader: NuScenesReader
    device: torch.device
    batch_size: int = 4
    name: str = "lss"
    _scene: str = ""
    _bev: dict[int, NDArray[np.float32]] = field(default_factory=dict)

    def keyframe_bev(self, scene: SceneRecord, keyframe_index: int) -> NDArray[np.float32]:
        """(cells, cells) float32 probabilities on the keyframe's BEV grid; computed in
        batches of the next ``batch_size`` keyframes (windows ask in time order)."""
        if scene.token != self._scene:
            self._scene, self._bev = scene.token, {}
        if keyframe_index not in self._bev:
            todo = [
                k
                for k in range(
                    keyframe_index, min(keyframe_index + self.batch_size, len(scene.keyframes))
                )
                if k not in self._bev
            ]
            probs = predict_keyframes(
                self.model,
                self.run,
                self.reader,
                [scene.keyframes[k] for k in todo],
                device=self.device,
                batch_size=self.batch_size,
            )
            self._bev.update(zip(todo, probs, strict=True))
        return self._bev[keyframe_index]

    def __call__(
        self, scene: SceneRecord, keyframe_index: int, grid: GridSpec, world_from_grid: FlatPose
    ) -> NDArray[np.float32]:
        return resample_probability(
            self.keyframe_bev(scene, keyframe_index),
            self.run.model.bev.grid,
            ego_flat_pose(scene.keyframes[keyframe_index]),
            grid,
            world_from_grid,
            samples_per_side=RESAMPLE_SAMPLES_PER_SIDE,
        )


def camera_source(ctx: SemanticsContext) -> CameraSemantics:
    """The registered ``lss`` factory.

    Raises:
        ConfigError: no model recorded, no dataroot, or a model file that changed.
    """
    if ctx.model is None:
        raise ConfigError(
            "semantics 'lss' needs a trained camera model: pass --semantics-model RUN (made "
            "by dogm lss train), or --semantics gt (the oracle upper bound) or none"
        )
    if ctx.dataroot is None or ctx.version is None:
        raise ConfigError("semantics 'lss' reads the cameras: the context needs a dataroot")
    device = resolve_device(ctx.device)
    run, model = _model(ctx.model, device)
    return CameraSemantics(
        run=run,
        model=model,
        reader=_reader(Path(ctx.dataroot), ctx.version),
        device=device,
        batch_size=ctx.batch_size,
    )
