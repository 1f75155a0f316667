"""Preprocessing: dataroot -> schema-v1 store. Wires the stages; holds no math.

- :mod:`~dogm_pipeline.preprocess.config`: :class:`PreprocessConfig`, what decides a store;
- :mod:`~dogm_pipeline.preprocess.assembly`: a scene's window and scene arrays;
- :mod:`~dogm_pipeline.preprocess.scene_task`: one scene as an independent task;
- :mod:`~dogm_pipeline.preprocess.cluster`: where the tasks run (in process, Dask, SLURM/OAR);
- :mod:`~dogm_pipeline.preprocess.execution`: tasks run there, outcomes as they complete;
- :mod:`~dogm_pipeline.preprocess.runner`: a run over many scenes, resumable;
- :mod:`~dogm_pipeline.preprocess.regen`: ``regen-flow``, the ground truth recomputed.
"""

from dogm_pipeline.preprocess.cluster import (
    CLUSTER_KINDS,
    ClusterConfig,
    ClusterInfo,
    job_script,
    make_jobqueue_cluster,
    open_cluster,
)
from dogm_pipeline.preprocess.config import LIDAR_RATES, LidarRate, PreprocessConfig
from dogm_pipeline.preprocess.execution import TaskOutcome, TaskRunner
from dogm_pipeline.preprocess.regen import (
    RegenResult,
    RegenSummary,
    RegenTask,
    regen_flow,
    regen_scene,
)
from dogm_pipeline.preprocess.runner import (
    PreprocessSummary,
    ProgressHooks,
    plan_scenes,
    preprocess,
    scene_status,
)
from dogm_pipeline.preprocess.scene_task import SceneResult, SceneTask, process_scene

__all__ = [
    "CLUSTER_KINDS",
    "ClusterConfig",
    "ClusterInfo",
    "LIDAR_RATES",
    "LidarRate",
    "PreprocessConfig",
    "PreprocessSummary",
    "ProgressHooks",
    "RegenResult",
    "RegenSummary",
    "RegenTask",
    "SceneResult",
    "SceneTask",
    "TaskOutcome",
    "TaskRunner",
    "job_script",
    "make_jobqueue_cluster",
    "open_cluster",
    "plan_scenes",
    "preprocess",
    "process_scene",
    "regen_flow",
    "regen_scene",
    "scene_status",
]
