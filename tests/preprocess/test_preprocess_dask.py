"""dogm preprocess and regen-flow on Dask, real processes over real TCP: a LocalCluster of two
workers, and a ``dask scheduler`` with two ``dask worker`` processes joined through
--scheduler (shared by the tests of this module), one of whose workers is SIGKILLed in the
middle of a scene. Each gives arrays identical to the single-process run."""

from __future__ import annotations

import json
import os
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zarr

from tests.fixtures.cli import run_cli
from tests.fixtures.processes import (
    dask_cluster,
    pid_listening_on,
    read_until,
    start_dogm,
    wait_for_workers,
)
from tests.fixtures.stores import assert_same_arrays, store_arrays
from tests.fixtures.worlds import SYNTH_VERSION


def _preprocess(world: Path, config: Path, out: Path, *extra: str):  # type: ignore[no-untyped-def]
    return run_cli(
        "preprocess", world, "--version", SYNTH_VERSION, "--out", out, "--config", config, *extra
    )


def test_two_local_workers_give_the_same_store(
    reference: Path, world: Path, config: Path, tmp_path: Path
) -> None:
    out = tmp_path / "w2.zarr"
    result = _preprocess(world, config, out, "--workers", "2", "--json")
    assert result.exit_code == 0, result.output
    assert_same_arrays(reference, out)
    text = " ".join(result.output.split())
    assert "scenes run on a local Dask cluster of 2 worker processes" in text
    workers = set(json.loads(result.stdout)["workers"].values())
    assert len(workers) == 2 and all(w.startswith("tcp://127.0.0.1:") for w in workers)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Address of a running ``dask scheduler`` with two single-threaded workers."""
    with dask_cluster(tmp_path_factory.mktemp("dask"), workers=2) as address:
        yield address


def test_an_existing_dask_cluster_gives_the_same_store(
    reference: Path, world: Path, config: Path, scheduler: str, tmp_path: Path
) -> None:
    out = tmp_path / "joined.zarr"
    result = _preprocess(world, config, out, "--scheduler", scheduler)
    assert result.exit_code == 0, result.output
    address = scheduler
    assert f"scenes run on the Dask cluster at {address}: 2 workers now" in " ".join(
        result.output.split()
    )
    assert_same_arrays(reference, out)


def test_worker_killed_mid_scene_is_rerun_and_the_store_is_identical(
    reference: Path, world: Path, config: Path, scheduler: str, tmp_path: Path
) -> None:
    out = tmp_path / "worker_killed.zarr"
    args = ("--version", SYNTH_VERSION, "--out", out, "--config", config)
    proc = start_dogm("preprocess", world, *args, "--scheduler", scheduler)
    try:
        lines = read_until(proc, " started on tcp://")
        # "<scene> started on tcp://127.0.0.1:PORT": that worker is filtering the scene now
        parts = lines[-1].split()
        scene, port = parts[0], int(parts[3].rsplit(":", 1)[1])
        os.kill(pid_listening_on(os.getpid(), port), signal.SIGKILL)  # its nanny restarts it
        rest, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = "".join(lines) + rest
    assert proc.returncode == 0, output
    # the run finished by itself and says which scene was rerun after its worker died
    assert f"{scene} written on tcp://" in output and "rerun 1x: its worker died" in output, output
    assert run_cli("validate", out).exit_code == 0
    assert_same_arrays(reference, out)


def test_regen_flow_on_two_workers_gives_the_same_store_as_on_one(
    reference: Path, world: Path, scheduler: str, tmp_path: Path
) -> None:
    one, two = tmp_path / "one.zarr", tmp_path / "two.zarr"
    shutil.copytree(reference, one)
    shutil.copytree(reference, two)
    scene = sorted(p.name for p in (two / "scenes").iterdir())[0]
    for rel in ("windows/vehicle", "windows/flow", f"scenes/{scene}/vehicle"):
        zarr.open_array(str(two / rel), mode="r+")[...] = 0  # regen must rewrite them all
    args = ("--dataroot", world, "--version", SYNTH_VERSION, "--flow", "rigid")
    assert run_cli("regen-flow", one, *args).exit_code == 0
    wait_for_workers(scheduler, 2)  # a worker killed by the test before is back
    result = run_cli("regen-flow", two, *args, "--scheduler", scheduler)
    assert result.exit_code == 0, result.output
    assert f"scenes run on the Dask cluster at {scheduler}: 2 workers" in " ".join(
        result.output.split()
    )
    assert_same_arrays(one, two)
    assert not np.array_equal(
        store_arrays(two)["windows/flow"], store_arrays(reference)["windows/flow"]
    )
