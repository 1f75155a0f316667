"""Where scenes run: the cluster options refused with a message naming them, the worker
environment, and the SLURM / OAR job scripts that dask-jobqueue would submit (no batch
system exists here: the scripts are built, never submitted)."""

from __future__ import annotations

from pathlib import Path

import pytest

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.preprocess.cluster import (
    MALLOC_ENVIRONMENT,
    ClusterConfig,
    job_script,
    open_cluster,
    worker_environment,
)

BAD = [
    ({"workers": 0}, "--workers must be >= 1"),
    ({"retries": -1}, "--retries must be >= 0"),
    ({"kind": "pbs"}, "--cluster must be one of ['local', 'slurm', 'oar']"),
    ({"scheduler": "tcp://h:1", "kind": "slurm"}, "--scheduler joins an existing cluster"),
    ({"scheduler": "tcp://h:1", "workers": 2}, "drop --workers"),
    ({"scheduler": "h:1"}, "must be an address such as tcp://HOST:PORT"),
    ({"cores": 4, "walltime": "01:00:00"}, "--cores, --walltime apply to --cluster slurm"),
    ({"kind": "slurm", "cores": 6, "processes": 4}, "must be a multiple of --processes 4"),
    ({"kind": "oar", "jobs": 0}, "--jobs must be >= 1"),
    ({"kind": "slurm", "jobqueue_config": Path("/nope.yaml")}, "/nope.yaml does not exist"),
]


@pytest.mark.parametrize(("fields", "message"), BAD)
def test_bad_cluster_options_are_named(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        ClusterConfig(**fields)  # type: ignore[arg-type]


def test_worker_environment_sets_threads_and_the_numba_cache(tmp_path: Path) -> None:
    env = worker_environment(4, tmp_path / "numba")
    assert env["NUMBA_NUM_THREADS"] == env["OMP_NUM_THREADS"] == "4"
    assert env["NUMBA_CACHE_DIR"] == str((tmp_path / "numba").resolve())


def test_local_workers_start_with_their_numba_threads_cache_and_malloc(tmp_path: Path) -> None:
    def settings() -> dict[str, object]:  # on the worker
        import os

        import numba

        return {
            "threads": numba.config.NUMBA_NUM_THREADS,
            "cache": numba.config.CACHE_DIR,
            "malloc": {k: os.environ.get(k) for k in MALLOC_ENVIRONMENT},
        }

    import os

    before = dict(os.environ)
    config = ClusterConfig(workers=2, numba_cache_dir=tmp_path, dashboard_address=None)
    with open_cluster(config) as client:
        assert client is not None
        found = list(client.run(settings).values())
    threads = max(1, len(os.sched_getaffinity(0)) // 2)
    assert found == [{"threads": threads, "cache": str(tmp_path), "malloc": MALLOC_ENVIRONMENT}] * 2
    assert dict(os.environ) == before  # the nannies' variables do not stay in this process


def test_slurm_job_script_carries_the_job_and_the_worker_command(tmp_path: Path) -> None:
    script = job_script(
        ClusterConfig(
            kind="slurm",
            cores=8,
            processes=4,
            memory="32GiB",
            walltime="02:00:00",
            queue="cpu",
            account="lab",
            job_directives=("--constraint=avx2",),
            numba_cache_dir=tmp_path / "numba",
        )
    )
    lines = script.splitlines()
    for line in (
        "#SBATCH -p cpu",
        "#SBATCH -A lab",
        "#SBATCH --cpus-per-task=8",
        "#SBATCH --mem=32G",
        "#SBATCH -t 02:00:00",
        "#SBATCH --constraint=avx2",
        "export NUMBA_NUM_THREADS=2",
        f"export NUMBA_CACHE_DIR={(tmp_path / 'numba').resolve()}",
    ):
        assert line in lines, script
    worker = next(line for line in lines if "distributed.cli.dask_worker tcp://" in line)
    # 4 workers of 8 GiB, each one scene at a time (the last --nthreads wins) on 2 cores
    assert "--nworkers 4" in worker and "--memory-limit 8.00GiB" in worker
    assert worker.endswith("--nthreads 1")


def test_oar_job_script_books_cores_walltime_and_memory_per_core(tmp_path: Path) -> None:
    config_file = tmp_path / "jobqueue.yaml"
    config_file.write_text("jobqueue:\n  oar:\n    job-script-prologue: ['module load python']\n")
    script = job_script(
        ClusterConfig(
            kind="oar",
            cores=8,
            memory="32GiB",
            walltime="04:00:00",
            queue="default",
            account="lab",
            memory_per_core_property="memcore",
            jobqueue_config=config_file,
        )
    )
    lines = script.splitlines()
    for line in (
        "#OAR -q default",
        "#OAR --project lab",
        "#OAR -l /nodes=1/core=8,walltime=04:00:00",
        "#OAR -p memcore>=4096",
        "module load python",
        "export NUMBA_NUM_THREADS=1",
    ):
        assert line in lines, script
    worker = next(line for line in lines if "distributed.cli.dask_worker tcp://" in line)
    assert "--nthreads 1" in worker and "--nworkers 8" in worker
    assert "--memory-limit 4.00GiB" in worker
