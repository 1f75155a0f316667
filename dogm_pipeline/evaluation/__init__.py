"""Accuracy of the filter against truth (``dogm eval-filter``).

Synthetic worlds: against ``synthetic_truth/<scene>.npz`` (:mod:`.synthetic_truth`). Real
data: against the keyframe annotations (:mod:`.annotations`; moving vehicles: >= 20 LiDAR
points, devkit velocity >= 0.5 m/s; parked vehicles: attribute ``vehicle.parked``). Only
keyframes after an object's first second in view count (in view: synthetic, its footprint
holds an occupied cell of the output; real, the annotation has >= 1 LiDAR point).

Both score each frame with :func:`.frame.score_frame` into pooled :class:`.counts.EvalCounts`,
whose :meth:`~.counts.EvalCounts.report` defines the rates; :func:`.dataset.evaluate_dataset`
runs the filter over a dataroot's scenes and picks the truth.
"""

from dogm_pipeline.evaluation.annotations import score_annotations
from dogm_pipeline.evaluation.counts import EvalCounts
from dogm_pipeline.evaluation.dataset import evaluate_dataset
from dogm_pipeline.evaluation.synthetic_truth import score_synthetic

__all__ = ["EvalCounts", "evaluate_dataset", "score_annotations", "score_synthetic"]
