"""Preprocessing: dataroot -> schema-v1 store. Wires the stages; holds no math.

- :mod:`~dogm_pipeline.preprocess.config`: :class:`PreprocessConfig`, what decides a store;
- :mod:`~dogm_pipeline.preprocess.assembly`: a scene's window and scene arrays;
- :mod:`~dogm_pipeline.preprocess.scene_task`: one scene as an independent task;
- :mod:`~dogm_pipeline.preprocess.runner`: a run over many scenes, resumable;
- :mod:`~dogm_pipeline.preprocess.regen`: ``regen-flow``, the ground truth recomputed.
"""

from dogm_pipeline.preprocess.config import LIDAR_RATES, LidarRate, PreprocessConfig
from dogm_pipeline.preprocess.regen import RegenSummary, regen_flow
from dogm_pipeline.preprocess.runner import (
    PreprocessSummary,
    ProgressHooks,
    plan_scenes,
    preprocess,
    scene_status,
)
from dogm_pipeline.preprocess.scene_task import SceneResult, SceneTask, process_scene

__all__ = [
    "LIDAR_RATES",
    "LidarRate",
    "PreprocessConfig",
    "PreprocessSummary",
    "ProgressHooks",
    "RegenSummary",
    "SceneResult",
    "SceneTask",
    "plan_scenes",
    "preprocess",
    "process_scene",
    "regen_flow",
    "scene_status",
]
