"""dogm preprocess end to end on a 2-scene synthetic world: store, validate, resume, refuse,
parallel workers, a real SIGKILL at random moments, --keep-going, regen-flow, the Dataset."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import xarray as xr
import zarr

from data_schemas import v1
from data_schemas.errors import ConfigError
from predictor.data.batch import WindowBatch
from predictor.data.dataset import WindowDataset, collate_windows
from tests.fixtures.cli import run_cli
from tests.fixtures.dataroots import keyframe_lidar_file, shadow_dataroot
from tests.fixtures.stores import store_arrays
from tests.fixtures.worlds import SYNTH_VERSION


def test_store_validates_and_reads_as_xarray_and_torch(reference: Path) -> None:
    result = run_cli("validate", reference)
    assert result.exit_code == 0, result.output
    ds = xr.open_zarr(reference, group="windows", consolidated=False)
    assert ds.sizes == {**ds.sizes, "window": 6, "row": 240, "col": 240, "input_channel": 6}
    assert ds["window_complete"].values.all()
    attrs = json.loads((reference / "zarr.json").read_text())["attributes"]
    assert attrs["schema_version"] == v1.SCHEMA_VERSION
    assert attrs["counts"]["windows"] == 6 and attrs["source"]["version"] == SYNTH_VERSION
    assert attrs["config"]["semantics"] == "gt"
    inputs = ds["inputs"].values.astype(np.float32)
    assert inputs[:, :, 0].max() > 0.5  # some unknown
    assert inputs[:, :, 2].max() > 0.5  # static structure
    np.testing.assert_array_equal(
        inputs[:, 2, 5] >= 0.5, ds["vehicle"].values[:, 0] >= 0.5
    )  # gt semantics at t

    data = WindowDataset(reference)
    assert len(data) == 6
    batch = collate_windows([data[0], data[1]])
    assert isinstance(batch, WindowBatch)
    assert batch.inputs.shape == (2, 3, 6, 240, 240) and batch.inputs.dtype == torch.float32
    assert batch.flow.shape == (2, 4, 2, 240, 240) and batch.flow_valid.dtype == torch.bool
    assert batch.instance.dtype == torch.int64 and batch.instance_dynamic.shape == (
        2,
        v1.MAX_INSTANCES,
    )
    no_vel = WindowDataset(reference, channels=("unknown", "dynamic", "static", "semantics"))
    torch.testing.assert_close(no_vel[0]["inputs"][:, 3], data[0]["inputs"][:, 5])
    loader = torch.utils.data.DataLoader(
        data, batch_size=3, num_workers=2, collate_fn=collate_windows
    )
    batches = list(loader)
    assert sum(int(b.index.numel()) for b in batches) == 6
    first = batches[0]  # built by __getitems__ in a worker: same as the items one by one
    for j in range(3):
        item = data[j]
        for name in ("inputs", "vehicle", "flow", "flow_valid", "instance", "instance_dynamic"):
            torch.testing.assert_close(getattr(first, name)[j], item[name])
    splits = set(ds["split"].values.tolist())
    assert sum(len(WindowDataset(reference, splits=[s])) for s in splits) == 6
    with pytest.raises(ConfigError, match="splits"):
        WindowDataset(reference, splits=["nope"])
    with pytest.raises(ConfigError, match="channels"):
        WindowDataset(reference, channels=("velocity_w",))


def test_rerun_skips_finished_scenes(reference: Path, world: Path, config: Path) -> None:
    before = store_arrays(reference)
    result = run_cli(
        "preprocess", world, "--version", SYNTH_VERSION, "--out", reference, "--config", config
    )
    assert result.exit_code == 0, result.output
    assert result.output.count("skipped") == 2 and "already in the store" in result.output
    after = store_arrays(reference)
    for key in before:
        np.testing.assert_array_equal(before[key], after[key])


def test_store_of_another_config_is_refused_unless_overwrite(
    reference: Path, world: Path, config: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "copy.zarr"
    shutil.copytree(reference, copy)
    args = (
        "preprocess",
        world,
        "--version",
        SYNTH_VERSION,
        "--out",
        copy,
        "--config",
        config,
        "--flow",
        "rigid",
    )
    result = run_cli(*args)
    assert result.exit_code == 1
    assert (
        f"store {copy} was made with another config (differs in ['ground_truth.flow_mode'])"
        in result.output
    )
    assert run_cli(*args, "--overwrite").exit_code == 0
    assert (
        json.loads((copy / "zarr.json").read_text())["attributes"]["config"]["ground_truth"][
            "flow_mode"
        ]
        == "rigid"
    )


def test_keep_going_skips_and_reports_a_bad_scene(
    world: Path, config: Path, tmp_path: Path
) -> None:
    bad = keyframe_lidar_file(world, SYNTH_VERSION, scene_index=1)
    root = shadow_dataroot(world, tmp_path / "root", replace={bad: b"\x00" * 7})
    out = tmp_path / "kg.zarr"
    args = ("preprocess", root, "--version", SYNTH_VERSION, "--out", out, "--config", config)
    result = run_cli(*args)
    assert result.exit_code == 1
    assert (
        "failed" in result.output
        and "truncated" in result.output
        and "--keep-going" in result.output
    )
    result = run_cli(*args, "--keep-going", "--json")
    assert result.exit_code == 2
    report = json.loads(result.stdout)
    # scenes run in order: the good first scene was committed by the first run (now skipped),
    # the bad second one fails again and is reported with the file it could not read
    names = [s["name"] for s in json.loads((out / "zarr.json").read_text())["attributes"]["scenes"]]
    good, failed_name = names
    assert list(report["skipped"]) == [good] and report["written"] == []
    assert list(report["failed"]) == [failed_name]
    assert "truncated" in report["failed"][failed_name]
    assert Path(bad).name in report["failed"][failed_name]
    validate = run_cli("validate", out)
    assert validate.exit_code == 1 and f"scenes/{failed_name}: scene missing" in validate.output
    assert WindowDataset(out).__len__() == 3  # only the good scene's windows are served


def test_regen_flow_recomputes_ground_truth_atomically(
    reference: Path, world: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "regen.zarr"
    shutil.copytree(reference, copy)
    # damage the ground truth (windows and a scene's filter-frame grids): regen restores it
    scene = json.loads((copy / "zarr.json").read_text())["attributes"]["scenes"][0]["name"]
    for rel in ("windows/vehicle", f"scenes/{scene}/vehicle", f"scenes/{scene}/instance"):
        arr = zarr.open_array(str(copy / rel), mode="r+")
        arr[...] = 0
    result = run_cli(
        "regen-flow", copy, "--dataroot", world, "--version", SYNTH_VERSION, "--flow", "rigid"
    )
    assert result.exit_code == 0, result.output
    assert run_cli("validate", copy).exit_code == 0
    a, b = store_arrays(reference), store_arrays(copy)
    assert sorted(a) == sorted(b)
    for key in a:  # everything but the flow is as preprocess made it
        if key != "windows/flow":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert (
        json.loads((copy / "zarr.json").read_text())["attributes"]["config"]["ground_truth"][
            "flow_mode"
        ]
        == "rigid"
    )
    # back to centroid: the original arrays exactly
    assert (
        run_cli(
            "regen-flow",
            copy,
            "--dataroot",
            world,
            "--version",
            SYNTH_VERSION,
            "--flow",
            "centroid",
        ).exit_code
        == 0
    )
    np.testing.assert_array_equal(store_arrays(copy)["windows/flow"], a["windows/flow"])


def test_regen_flow_keeps_the_stored_filter_config(
    reference: Path, world: Path, tmp_path: Path
) -> None:
    # a store whose filter section predates a setting (here: the output velocity fusion)
    # must keep saying so after regen-flow, or a resume would pass the config check and
    # append scenes made another way
    import zarr as zarr_mod

    copy = tmp_path / "old_filter.zarr"
    shutil.copytree(reference, copy)
    root = zarr_mod.open_group(str(copy), mode="r+")
    config = dict(root.attrs["config"])
    old_filter = {
        k: v
        for k, v in config["filter"].items()
        if not k.startswith(("velocity_fusion", "fusion_"))
    }
    root.attrs["config"] = {**config, "filter": old_filter}
    result = run_cli(
        "regen-flow", copy, "--dataroot", world, "--version", SYNTH_VERSION, "--flow", "rigid"
    )
    assert result.exit_code == 0, result.output
    after = json.loads((copy / "zarr.json").read_text())["attributes"]["config"]
    assert after["filter"] == old_filter
    assert after["ground_truth"]["flow_mode"] == "rigid"
    assert {k: v for k, v in after.items() if k not in ("filter", "ground_truth")} == {
        k: v for k, v in config.items() if k not in ("filter", "ground_truth")
    }


def test_the_sweeps_after_the_last_keyframe_are_not_filtered(synth_dataroot: Path) -> None:
    """They make no output (nuScenes' sweeps go on after a scene's last sample)."""
    import dataclasses

    from dogm_pipeline.preprocess.scene_task import _through_last_keyframe
    from dogm_pipeline.sensors import NuScenesReader

    scene = NuScenesReader(synth_dataroot, SYNTH_VERSION).scene("synth-0001")
    assert scene.lidar[-1].is_key_frame and _through_last_keyframe(scene) is scene
    cut = [i for i, s in enumerate(scene.lidar) if s.is_key_frame][-2]
    tail = dataclasses.replace(scene, lidar=scene.lidar[: cut + 4])
    assert _through_last_keyframe(tail).lidar == scene.lidar[: cut + 1]
