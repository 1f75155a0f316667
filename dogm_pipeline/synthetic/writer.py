"""``write_world``: a seeded synthetic world written as a nuScenes dataroot."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from dogm_pipeline.errors import DogmError
from dogm_pipeline.synthetic import rig
from dogm_pipeline.synthetic.agents import plan_scene
from dogm_pipeline.synthetic.config import SynthConfig
from dogm_pipeline.synthetic.network import (
    add_vegetation_and_clutter,
    build_static_world,
    map_mask,
)
from dogm_pipeline.synthetic.scene import SCENE_GAP_US, SceneIds, simulate_scene
from dogm_pipeline.synthetic.tables import (
    Record,
    calibrated_sensor_record,
    make_token,
    vocabulary_tables,
    write_tables,
)
from dogm_pipeline.synthetic.truth import TRUTH_DIR, check_truth, write_npz_deterministic

#: Bump when the same config starts to give other files.
GENERATOR_VERSION = "1"
VERSION = "v1.0-synthetic"
LOCATION = "singapore-onenorth"


class SynthOutputError(DogmError):
    """The output folder of a synthetic world cannot be created or written."""


def write_world(out_dir: Path, cfg: SynthConfig) -> list[str]:
    """Generate a world and write it as a nuScenes dataroot; return the scene names.

    See :func:`_write_world`; file-system failures raise :class:`SynthOutputError`.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise SynthOutputError(f"{out_dir} exists and is not a folder: choose another OUT")
    try:
        return _write_world(out_dir, cfg)
    except OSError as exc:
        raise SynthOutputError(f"cannot write the synthetic world to {out_dir}: {exc}") from exc


def _write_world(out_dir: Path, cfg: SynthConfig) -> list[str]:
    """Generate a world and write it as a nuScenes dataroot; return the scene names.

    Writes ``out_dir/v1.0-synthetic/*.json`` (the 13 tables), ``samples/`` and ``sweeps/``
    (LIDAR_TOP ``.pcd.bin`` and camera ``.jpg`` files), ``maps/<token>.png`` and
    ``synthetic_truth/<scene_name>.npz`` (see :mod:`dogm_pipeline.synthetic.truth`) and
    ``synthetic_truth/config.json`` (the config and generator version). Files
    of an earlier world in ``out_dir`` are overwritten, others are left alone. Same config,
    same bytes.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    world = build_static_world(np.random.default_rng([cfg.seed, 0]))
    if cfg.vegetation_spacing_m > 0.0 or cfg.clutter_spacing_m > 0.0:
        # its own stream: the rest of the world is the same with or without it
        world = add_vegetation_and_clutter(
            world,
            np.random.default_rng([cfg.seed, 7]),
            vegetation_spacing_m=cfg.vegetation_spacing_m,
            clutter_spacing_m=cfg.clutter_spacing_m,
        )
    tables: dict[str, list[Record]] = vocabulary_tables()
    log_token = make_token(cfg.seed, "log")
    logfile = f"n015-synthetic-seed{cfg.seed}"
    cs_tokens = {
        s.channel: make_token(cfg.seed, "calibrated_sensor", s.channel, cfg.camera_scale)
        for s in (rig.LIDAR_TOP, *rig.CAMERAS)
    }
    sensors = (rig.LIDAR_TOP, *rig.CAMERAS) if cfg.cameras else (rig.LIDAR_TOP,)
    tables["calibrated_sensor"] = [
        calibrated_sensor_record(cs_tokens[s.channel], s, cfg.camera_scale) for s in sensors
    ]
    tables["log"] = [
        {
            "token": log_token,
            "logfile": logfile,
            "vehicle": "n015",
            "date_captured": "2018-07-24",
            "location": LOCATION,
        }
    ]
    map_token = make_token(cfg.seed, "map")
    map_filename = f"maps/{map_token}.png"
    (out_dir / "maps").mkdir(parents=True, exist_ok=True)
    ok, png = cv2.imencode(".png", map_mask(world), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    assert ok, "OpenCV encodes any uint8 image"
    (out_dir / map_filename).write_bytes(png.tobytes())
    tables["map"] = [
        {
            "category": "semantic_prior",
            "token": map_token,
            "filename": map_filename,
            "log_tokens": [log_token],
        }
    ]
    for name in ("scene", "sample", "sample_data", "ego_pose", "sample_annotation", "instance"):
        tables[name] = []
    scene_names: list[str] = []
    scene_period_us = (cfg.num_sweeps - 1) * rig.SWEEP_PERIOD_US + SCENE_GAP_US
    for index in range(cfg.num_scenes):
        name = cfg.scene_name(index)
        ids = SceneIds(
            seed=cfg.seed,
            index=index,
            name=name,
            token=make_token(cfg.seed, "scene", name),
            log_token=log_token,
            logfile=logfile,
            calibrated_sensor_tokens=cs_tokens,
            first_timestamp_us=cfg.start_timestamp_us + index * scene_period_us,
        )
        plan = plan_scene(np.random.default_rng([cfg.seed, 1, index]), world, cfg)
        result = simulate_scene(out_dir, cfg, world, plan, ids)
        for table, records in result.records.items():
            tables[table].extend(records)
        check_truth(result.truth)
        write_npz_deterministic(out_dir / TRUTH_DIR / f"{name}.npz", result.truth)
        scene_names.append(name)
    write_tables(out_dir / VERSION, tables)
    provenance = {"generator_version": GENERATOR_VERSION, "config": cfg.to_dict()}
    (out_dir / TRUTH_DIR / "config.json").write_text(json.dumps(provenance, indent=1) + "\n")
    return scene_names
