"""Synthetic nuScenes-format worlds with known ground truth (see :func:`write_world`)."""

from dogm_pipeline.synthetic.config import SynthConfig
from dogm_pipeline.synthetic.ground import ground_height_m
from dogm_pipeline.synthetic.writer import TRUTH_DIR, VERSION, write_world

__all__ = ["TRUTH_DIR", "VERSION", "SynthConfig", "ground_height_m", "write_world"]
