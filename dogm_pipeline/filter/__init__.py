"""The particle DOGM filter: LiDAR -> four-state grids (free, static, dynamic, unknown) with
world-referenced velocities (Nuss et al. 2018; CONVENTIONS.md §3)."""

from dogm_pipeline.filter.config import RATE_REFERENCE_S, FilterConfig, SensorModelConfig
from dogm_pipeline.filter.errors import FilterError
from dogm_pipeline.filter.frames import (
    STATE_NAMES,
    DogmFrame,
    frame_from_filter,
    iter_scene,
    run_scene,
)
from dogm_pipeline.filter.particle_filter import ParticleFilter
from dogm_pipeline.filter.sensor_model import InverseSensorModel

__all__ = [
    "RATE_REFERENCE_S",
    "STATE_NAMES",
    "DogmFrame",
    "FilterConfig",
    "FilterError",
    "InverseSensorModel",
    "ParticleFilter",
    "SensorModelConfig",
    "frame_from_filter",
    "iter_scene",
    "run_scene",
]
