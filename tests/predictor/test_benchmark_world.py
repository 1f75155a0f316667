"""The benchmark's world stage: which recorded synthetic world counts as complete."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dogm_pipeline.synthetic import TRUTH_DIR
from dogm_pipeline.synthetic.writer import GENERATOR_VERSION
from predictor.benchmark.config import BenchmarkConfig, BenchmarkLayout
from predictor.benchmark.stages import BenchmarkError, build_world, synth_config


def test_a_world_written_before_a_new_synth_option_is_complete(tmp_path: Path) -> None:
    """A world's recorded config lacks the options added to SynthConfig after it was written
    (lidar_reflection_max_cos here); their defaults write what it was written with, so the
    stage takes it as complete instead of refusing the folder. Another value is refused."""
    layout = BenchmarkLayout(tmp_path)
    config = BenchmarkConfig()
    record = {
        "generator_version": GENERATOR_VERSION,
        "config": json.loads(json.dumps(synth_config(config).to_dict())),
    }
    del record["config"]["lidar_reflection_max_cos"]
    marker = layout.world / TRUTH_DIR / "config.json"
    marker.parent.mkdir(parents=True)
    marker.write_text(json.dumps(record))
    assert build_world(layout, config) == 0.0
    record["config"]["seed"] += 1
    marker.write_text(json.dumps(record))
    with pytest.raises(BenchmarkError, match="another config"):
        build_world(layout, config)
