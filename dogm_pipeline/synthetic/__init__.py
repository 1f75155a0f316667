"""Synthetic nuScenes-format worlds with known ground truth.

``write_world(out_dir, SynthConfig(...))`` writes a dataroot that
``NuScenes(version="v1.0-synthetic", dataroot=out_dir)`` loads: the 13 tables, LIDAR_TOP
sweeps (20 Hz, keyframes every 10th sweep under ``samples/``, the others under ``sweeps/``),
6 cameras at 12 Hz, a semantic-prior map PNG (0.1 m per pixel) and one truth file per scene,
``synthetic_truth/<scene>.npz`` (read it with :func:`read_truth`; arrays in
:mod:`dogm_pipeline.synthetic.truth`).

The world: a 5 x 5 grid of streets 70 m apart (14 m roads, 3 m sidewalks, left-hand traffic),
buildings, walls and poles beside them, on a gently undulating ground
(:func:`ground_height_m`). Each scene has its own ego route and agents (:mod:`agents`).
The LiDAR is an HDL-32E with nuScenes' extrinsics, ray cast with a rolling revolution and
expressed in the sensor frame at the sweep timestamp (:mod:`lidar`); cameras render boxes
with a z-buffer (:mod:`camera`).

Simplifications to know: every object is a yaw-rotated box; the ego body is not modelled
(no ego returns, no occlusion by it); ``num_lidar_pts`` counts the returns of the object in
the keyframe sweep (a moving object's returns trail its box by up to v x 50 ms, as in real
sweeps); visibility is the fraction of LiDAR rays that reach the object unobstructed.
"""

from dogm_pipeline.synthetic.config import SynthConfig
from dogm_pipeline.synthetic.ground import ground_height_m
from dogm_pipeline.synthetic.truth import TRUTH_DIR, read_truth
from dogm_pipeline.synthetic.writer import VERSION, SynthOutputError, write_world

__all__ = [
    "TRUTH_DIR",
    "VERSION",
    "SynthConfig",
    "SynthOutputError",
    "ground_height_m",
    "read_truth",
    "write_world",
]
