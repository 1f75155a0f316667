"""Ground truth from annotated boxes (CONVENTIONS.md §4): vehicle grids with sub-cell
coverage, per-window instance maps, backward flows (centroid or rigid), validity masks and
per-instance dynamic flags. No slow-vehicle freezing."""

from dogm_pipeline.ground_truth.boxes import FlatBoxes, vehicle_boxes
from dogm_pipeline.ground_truth.config import (
    TWO_WHEELER_CATEGORIES,
    VEHICLE_CATEGORIES,
    FlowMode,
    GroundTruthConfig,
)
from dogm_pipeline.ground_truth.raster import Footprints, rasterize_footprints
from dogm_pipeline.ground_truth.window import (
    FrameTruth,
    GroundTruthError,
    WindowTruth,
    ego_flat_pose,
    frame_ground_truth,
    vehicle_coverage,
    window_ground_truth,
)

__all__ = [
    "TWO_WHEELER_CATEGORIES",
    "VEHICLE_CATEGORIES",
    "FlatBoxes",
    "FlowMode",
    "Footprints",
    "FrameTruth",
    "GroundTruthConfig",
    "GroundTruthError",
    "WindowTruth",
    "ego_flat_pose",
    "frame_ground_truth",
    "rasterize_footprints",
    "vehicle_boxes",
    "vehicle_coverage",
    "window_ground_truth",
]
