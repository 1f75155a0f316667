"""SynthConfig validation, byte-identical output for a seed, and ``dogm synth`` end to end."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyquaternion import Quaternion

from dogm_pipeline.synthetic import TRUTH_DIR, VERSION, SynthConfig, write_world
from dogm_pipeline.synthetic.tables import quaternion_wxyz
from dogm_pipeline.synthetic.truth import REQUIRED_ARRAYS


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"num_scenes": 0}, "num_scenes"),
        ({"duration_s": 0.5}, "duration_s"),
        ({"duration_s": float("nan")}, "duration_s"),
        ({"seed": -1}, "seed"),
        ({"camera_scale": 0.0}, "camera_scale"),
        ({"camera_scale": 2.0}, "camera_scale"),
        ({"num_pedestrians": -3}, "num_pedestrians"),
        ({"lidar_range_noise_m": 1.0}, "lidar_range_noise_m"),
        ({"lidar_dropout": 0.7}, "lidar_dropout"),
        ({"jpeg_quality": 0}, "jpeg_quality"),
        ({"num_scenes": 2, "val_scenes": 3}, "val_scenes"),
    ],
)
def test_bad_config_names_the_parameter(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=rf"SynthConfig\.{name} must be"):
        SynthConfig(**kwargs)


def test_the_last_val_scenes_are_named_for_the_val_split() -> None:
    cfg = SynthConfig(num_scenes=3, val_scenes=1)
    assert [cfg.scene_name(i) for i in range(3)] == ["synth-0001", "synth-0002", "synth-val-0003"]
    assert SynthConfig(num_scenes=2).scene_name(1) == "synth-0002"


def test_config_is_frozen_and_keyword_only() -> None:
    cfg = SynthConfig(num_scenes=1, duration_s=20.0, seed=0, camera_scale=0.25)
    assert cfg.num_keyframes == 41 and cfg.num_sweeps == 401
    assert cfg.image_size_px == (400, 225)
    with pytest.raises(AttributeError):
        cfg.seed = 1  # type: ignore[misc]
    with pytest.raises(TypeError):
        SynthConfig(1)  # type: ignore[misc]


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_same_seed_gives_identical_bytes(tmp_path: Path) -> None:
    cfg = SynthConfig(num_scenes=2, duration_s=1.0, seed=11, camera_scale=0.05)
    a, b = tmp_path / "a", tmp_path / "b"
    assert write_world(a, cfg) == write_world(b, cfg) == ["synth-0001", "synth-0002"]
    da, db = _digest(a), _digest(b)
    assert len(da) > 100
    assert da == db
    other = _digest_of_seed(tmp_path / "c", 12)
    assert other[f"{VERSION}/sample_data.json"] != da[f"{VERSION}/sample_data.json"]


def _digest_of_seed(out: Path, seed: int) -> dict[str, str]:
    write_world(out, SynthConfig(duration_s=1.0, seed=seed, camera_scale=0.05, cameras=False))
    return _digest(out)


def test_truth_has_the_required_arrays(tmp_path: Path) -> None:
    write_world(tmp_path, SynthConfig(duration_s=1.0, seed=2, cameras=False))
    with np.load(tmp_path / TRUTH_DIR / "synth-0001.npz") as f:
        assert set(REQUIRED_ARRAYS) <= set(f.files)
        assert f["object_instance_token"].dtype.kind == "U"
        assert f["object_pose"].dtype == np.float64
    assert not list(tmp_path.glob("samples/CAM_*"))


def test_world_records_its_config(tmp_path: Path) -> None:
    cfg = SynthConfig(duration_s=1.0, seed=9, cameras=False)
    write_world(tmp_path, cfg)
    saved = json.loads((tmp_path / TRUTH_DIR / "config.json").read_text())
    assert saved["config"] == cfg.to_dict()


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=4, max_size=4))
def test_quaternion_of_matrix_round_trips(wxyz: list[float]) -> None:
    q = np.array(wxyz)
    if np.linalg.norm(q) < 1e-3:
        return
    rot = Quaternion(q / np.linalg.norm(q)).rotation_matrix
    back = quaternion_wxyz(rot)
    assert back[0] >= 0.0
    np.testing.assert_allclose(Quaternion(back).rotation_matrix, rot, atol=1e-9)


def test_realistic_lidar_preset_and_its_validation() -> None:
    from dogm_pipeline.synthetic.config import REALISTIC_LIDAR

    assert not SynthConfig().realistic_lidar
    cfg = SynthConfig.realistic(seed=3)
    assert cfg.realistic_lidar and cfg.seed == 3
    assert all(getattr(cfg, k) == v for k, v in REALISTIC_LIDAR.items())
    for kwargs, name in (
        ({"lidar_dropout_run_beams": 0.5}, "lidar_dropout_run_beams"),
        ({"lidar_reflection_fraction": 0.9}, "lidar_reflection_fraction"),
        ({"vegetation_spacing_m": 1.0}, "vegetation_spacing_m"),
        ({"clutter_spacing_m": -1.0}, "clutter_spacing_m"),
        ({"vegetation_extinction_per_m": 0.0}, "vegetation_extinction_per_m"),
    ):
        with pytest.raises(ValueError, match=rf"SynthConfig\.{name} must be"):
            SynthConfig(**kwargs)


def test_vegetation_and_clutter_join_the_static_world_and_leave_the_traffic_alone(
    tmp_path: Path,
) -> None:
    from dogm_pipeline.synthetic.network import MATERIAL_CLUTTER, MATERIAL_VEGETATION

    base = SynthConfig(num_scenes=1, duration_s=1.0, seed=5, cameras=False)
    real = SynthConfig.realistic(num_scenes=1, duration_s=1.0, seed=5, cameras=False)
    names = write_world(tmp_path / "base", base)
    write_world(tmp_path / "real", real)
    a = np.load(tmp_path / "base" / TRUTH_DIR / f"{names[0]}.npz")
    b = np.load(tmp_path / "real" / TRUTH_DIR / f"{names[0]}.npz")
    # the same traffic and ego
    for key in ("ego_pose", "object_pose", "object_velocity_mps", "object_present"):
        np.testing.assert_array_equal(a[key], b[key])
    # the same buildings, walls and poles, then vegetation and clutter after them
    n = len(a["static_boxes"])
    np.testing.assert_array_equal(b["static_boxes"][:n], a["static_boxes"])
    extra = b["static_material"][n:]
    assert (extra == MATERIAL_VEGETATION).sum() > 50 and (extra == MATERIAL_CLUTTER).sum() > 50
    # the sweeps differ (dropout runs, reflections, what the vegetation hides)
    pa = sorted((tmp_path / "base" / "samples" / "LIDAR_TOP").iterdir())[0].read_bytes()
    pb = sorted((tmp_path / "real" / "samples" / "LIDAR_TOP").iterdir())[0].read_bytes()
    assert pa != pb
    # seen by `dogm lidar-stats`: the realistic sweeps hold the below-ground returns of
    # scene-0916, far out (its median 38 m), where grazing rays meet the road
    from dogm_pipeline.evaluation.lidar_stats import dataset_lidar_stats
    from dogm_pipeline.filter import FilterConfig

    sa, sb = (
        dataset_lidar_stats(tmp_path / w, VERSION, FilterConfig())[names[0]]
        for w in ("base", "real")
    )
    assert sb["below_ground_fraction"] > 2 * sa["below_ground_fraction"]
    assert sb["below_ground_range_m_q50"] > 20.0 and sb["below_ground_range_m_q10"] > 12.0
    assert sb["beams_missing_fraction"] > 2 * sa["beams_missing_fraction"]
