"""Camera semantics: a Lift-Splat-Shoot network (Philion & Fidler, ECCV 2020) that turns the
six cameras of a keyframe into vehicle semantics on a BEV grid (the only torch user of
``dogm_pipeline``).

- :mod:`~.config`, :mod:`~.presets`: the frozen configs and the ``lss`` / ``tiny`` presets;
- :mod:`~.image_encoder` (lift), :mod:`~.geometry`, :mod:`~.splat`, :mod:`~.bev_encoder`
  (shoot), :mod:`~.network`: the model;
- :mod:`~.augment`, :mod:`~.data`: keyframes as samples, LSS's augmentation, the targets;
- :mod:`~.training`, :mod:`~.evaluation`, :mod:`~.metrics`, :mod:`~.runs`: train, score,
  run directories;
- :mod:`~.inference`, :mod:`~.source`: batched inference and the ``lss`` semantics source;
- :mod:`~.bench`: ``dogm bench lss``.
"""

from dogm_pipeline.semantics.camera.config import (
    AugmentConfig,
    BevConfig,
    CameraModelConfig,
    CameraOptimConfig,
    CameraRunConfig,
    LiftConfig,
)
from dogm_pipeline.semantics.camera.evaluation import (
    EvalConfig,
    evaluate_camera,
    evaluate_on_dataroot,
    evaluate_run,
)
from dogm_pipeline.semantics.camera.network import LiftSplatShoot
from dogm_pipeline.semantics.camera.presets import PRESETS, camera_preset
from dogm_pipeline.semantics.camera.runs import load_camera_run, model_record, validation_report
from dogm_pipeline.semantics.camera.training import CameraTask, train_camera, train_on_dataroot

__all__ = [
    "PRESETS",
    "AugmentConfig",
    "BevConfig",
    "CameraModelConfig",
    "CameraOptimConfig",
    "CameraRunConfig",
    "CameraTask",
    "EvalConfig",
    "LiftConfig",
    "LiftSplatShoot",
    "camera_preset",
    "evaluate_camera",
    "evaluate_on_dataroot",
    "evaluate_run",
    "load_camera_run",
    "model_record",
    "train_camera",
    "train_on_dataroot",
    "validation_report",
]
