"""Where scene tasks run: in this process, on a Dask ``LocalCluster``, on an existing Dask
cluster, or on SLURM / OAR batch jobs through dask-jobqueue.

Every worker runs one scene at a time (one Dask thread) and gives its cores to the numba and
torch threads of that scene: numba's ``parallel=True`` kernels launched from several threads
of one process have hung (dask #5132), and scenes are independent, so one scene per worker
loses nothing. The environment of a worker is set before it starts (numba reads
``NUMBA_NUM_THREADS`` and ``NUMBA_CACHE_DIR`` once, when it is imported).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from dogm_pipeline.errors import ConfigError

if TYPE_CHECKING:
    from dask_jobqueue import JobQueueCluster
    from distributed import Client

log = logging.getLogger(__name__)

ClusterKind = Literal["local", "slurm", "oar"]
CLUSTER_KINDS: tuple[str, ...] = ("local", "slurm", "oar")
#: the batch-system prefix of a job directive, per kind
_DIRECTIVE_PREFIX = {"slurm": "#SBATCH", "oar": "#OAR"}


@dataclass(frozen=True, kw_only=True)
class ClusterConfig:
    """Where the scene tasks of ``dogm preprocess`` and ``dogm regen-flow`` run.

    Attributes:
        kind: ``local`` (this machine), ``slurm`` or ``oar`` (batch jobs through dask-jobqueue).
        workers: local worker processes; 1 runs every scene in this process, no cluster.
        scheduler: ``tcp://HOST:PORT`` of a running Dask scheduler whose workers run the
            scenes (kind ``local`` only; no workers are started).
        jobs: batch jobs to submit (slurm, oar).
        cores: CPU cores one job books (slurm, oar).
        processes: worker processes per job (default: ``cores``, one single-threaded worker
            per core); each worker's numba and torch threads get ``cores // processes``.
        memory: memory one job books, e.g. ``"64GiB"`` (slurm, oar; split evenly among its
            workers), or each local worker may use (default: the machine's, split evenly).
            A worker that passes it is restarted by its nanny and its scene rerun.
        walltime: job time limit ``HH:MM:SS`` (slurm, oar).
        queue: SLURM partition or OAR queue.
        account: SLURM account (``-A``) or OAR project (``--project``).
        job_directives: extra job-script directives without their prefix, e.g.
            ``"--constraint=avx2"`` (SLURM) or ``"-t besteffort"`` (OAR).
        jobqueue_config: a YAML file of dask-jobqueue settings (its ``jobqueue:`` section,
            e.g. ``python``, ``interface``, ``local-directory``, ``job-script-prologue``);
            the options above override it.
        memory_per_core_property: the OAR node property of memory per core in MiB (e.g.
            ``memcore``), so that the reservation matches the worker's memory limit.
        retries: times a scene is rerun after the worker running it died (killed, out of
            memory, node lost) before it is reported failed; Dask's ``allowed-failures``. On
            an existing cluster (``scheduler``) the scheduler's own setting applies.
        numba_cache_dir: ``NUMBA_CACHE_DIR`` of the workers, a folder every worker can
            write (shared across machines on a cluster); default: numba's own choice
            (``__pycache__`` beside the code where writable, else the user's cache folder),
            or this process's ``NUMBA_CACHE_DIR`` when set.
        dashboard_address: where the scheduler this run starts serves its dashboard
            (``":0"``: any free port; None: no dashboard).
    """

    kind: ClusterKind = "local"
    workers: int = 1
    scheduler: str | None = None
    jobs: int = 1
    cores: int | None = None
    processes: int | None = None
    memory: str | None = None
    walltime: str | None = None
    queue: str | None = None
    account: str | None = None
    job_directives: tuple[str, ...] = ()
    jobqueue_config: Path | None = None
    memory_per_core_property: str | None = None
    retries: int = 2
    numba_cache_dir: Path | None = None
    dashboard_address: str | None = ":8787"

    def __post_init__(self) -> None:
        if self.kind not in CLUSTER_KINDS:
            raise ConfigError(f"--cluster must be one of {list(CLUSTER_KINDS)}, got {self.kind!r}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")
        if self.retries < 0:
            raise ConfigError(f"--retries must be >= 0, got {self.retries}")
        if self.scheduler is not None:
            if self.kind != "local":
                raise ConfigError(
                    "--scheduler joins an existing cluster and --cluster starts one: pass one"
                )
            if self.workers != 1:
                raise ConfigError(
                    "--workers starts local workers; with --scheduler the cluster's own "
                    "workers run the scenes: drop --workers"
                )
            if "://" not in self.scheduler:
                raise ConfigError(
                    f"--scheduler must be an address such as tcp://HOST:PORT, got {self.scheduler!r}"
                )
        if self.kind == "local":
            batch = {
                "--jobs": self.jobs != 1,
                "--cores": self.cores is not None,
                "--processes": self.processes is not None,
                "--walltime": self.walltime is not None,
                "--queue": self.queue is not None,
                "--account": self.account is not None,
                "--job-directive": bool(self.job_directives),
                "--jobqueue-config": self.jobqueue_config is not None,
            }
            given = [k for k, v in batch.items() if v]
            if given:
                raise ConfigError(f"{', '.join(given)} apply to --cluster slurm or oar only")
            return
        if self.jobs < 1:
            raise ConfigError(f"--jobs must be >= 1, got {self.jobs}")
        if self.cores is not None and self.cores < 1:
            raise ConfigError(f"--cores must be >= 1, got {self.cores}")
        if self.processes is not None:
            if self.processes < 1:
                raise ConfigError(f"--processes must be >= 1, got {self.processes}")
            if self.cores is not None and self.cores % self.processes:
                raise ConfigError(
                    f"--cores {self.cores} must be a multiple of --processes {self.processes} "
                    "(every worker gets the same number of cores)"
                )
        if self.jobqueue_config is not None and not Path(self.jobqueue_config).is_file():
            raise ConfigError(f"--jobqueue-config {self.jobqueue_config} does not exist")

    def for_tasks(self, count: int) -> ClusterConfig:
        """This config with no more local workers than ``count`` tasks need."""
        if self.kind != "local" or self.scheduler is not None:
            return self
        return dataclasses.replace(self, workers=max(1, min(self.workers, count)))

    @property
    def in_process(self) -> bool:
        """True when the scenes run in this process (one local worker, no cluster)."""
        return self.kind == "local" and self.scheduler is None and self.workers == 1


#: glibc malloc settings of a worker, read when its process starts. Dask's nanny sets
#: MALLOC_TRIM_THRESHOLD_=65536, which also freezes the mmap threshold at 128 KiB: every
#: array the filter allocates per cycle (a 2.5 MB grid) is then mmapped, page-faulted and
#: unmapped (docs/scale-out.md). These keep such arrays on the heap, as glibc's default does;
#: a nanny keeps a value its own environment already has (a job script exports them).
MALLOC_ENVIRONMENT: dict[str, str] = {
    "MALLOC_MMAP_THRESHOLD_": str(32 * 2**20),
    "MALLOC_TRIM_THRESHOLD_": str(128 * 2**20),
}


def worker_environment(threads: int, numba_cache_dir: Path | None) -> dict[str, str]:
    """Environment variables of a worker process whose scene may use ``threads`` cores."""
    env = {
        "NUMBA_NUM_THREADS": str(threads),
        # torch and the BLAS libraries size their pools from these on import
        "OMP_NUM_THREADS": str(threads),
        "MKL_NUM_THREADS": str(threads),
        "OPENBLAS_NUM_THREADS": str(threads),
        **MALLOC_ENVIRONMENT,
    }
    cache = numba_cache_dir if numba_cache_dir is not None else os.environ.get("NUMBA_CACHE_DIR")
    if cache:
        env["NUMBA_CACHE_DIR"] = str(Path(cache).expanduser().resolve())
    return env


def _local_threads(workers: int) -> int:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) // workers)


def _job_layout(config: ClusterConfig) -> tuple[int, int, int]:
    """(cores, processes, threads per worker) of one job, after the jobqueue config file."""
    import dask

    cores = config.cores or dask.config.get(f"jobqueue.{config.kind}.cores")
    if cores is None:
        raise ConfigError(
            f"--cluster {config.kind} needs --cores (CPU cores per job) or jobqueue.{config.kind}.cores "
            "in --jobqueue-config"
        )
    processes = (
        config.processes or dask.config.get(f"jobqueue.{config.kind}.processes") or int(cores)
    )
    if int(cores) % int(processes):
        raise ConfigError(f"cores per job {cores} must be a multiple of processes {processes}")
    return int(cores), int(processes), int(cores) // int(processes)


def _flatten(prefix: str, value: Any) -> dict[str, Any]:
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_flatten(f"{prefix}.{k}" if prefix else str(k), v))
        return out
    return {prefix: value}


@contextlib.contextmanager
def _jobqueue_settings(config: ClusterConfig) -> Iterator[None]:
    """The jobqueue config file's settings, leaf by leaf over dask's defaults."""
    import dask

    if config.jobqueue_config is None:
        yield
        return
    import yaml

    try:
        data = yaml.safe_load(Path(config.jobqueue_config).read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"--jobqueue-config {config.jobqueue_config} is not valid YAML: {exc}"
        ) from None
    if not isinstance(data, Mapping) or set(data) - {"jobqueue"}:
        raise ConfigError(
            f"--jobqueue-config {config.jobqueue_config} must hold one top-level key, "
            "jobqueue: (dask-jobqueue's configuration format)"
        )
    with dask.config.set(_flatten("", data)):
        yield


def make_jobqueue_cluster(config: ClusterConfig) -> JobQueueCluster:
    """The SLURM or OAR cluster of ``config`` (its scheduler starts here; no job is
    submitted until it is scaled). Close it when done.

    Raises:
        ConfigError: dask-jobqueue is not installed, or cores / memory are missing.
    """
    return _jobqueue_cluster(config)[0]


def _jobqueue_cluster(config: ClusterConfig) -> tuple[JobQueueCluster, tuple[int, int, int]]:
    try:
        from dask_jobqueue import OARCluster, SLURMCluster
    except ImportError:
        raise ConfigError(
            f"--cluster {config.kind} needs dask-jobqueue: pip install 'dogm-flow[hpc]'"
        ) from None
    import dask

    with _jobqueue_settings(config), dask.config.set(_scheduler_settings(config)):
        cores, processes, threads = _job_layout(config)
        env = worker_environment(threads, config.numba_cache_dir)
        prologue = list(dask.config.get(f"jobqueue.{config.kind}.job-script-prologue") or [])
        prologue += [f"export {k}={v}" for k, v in env.items()]
        extra_args = list(dask.config.get(f"jobqueue.{config.kind}.worker-extra-args") or [])
        if threads > 1:
            # jobqueue gives each worker cores // processes Dask threads; a worker must run
            # one scene at a time (module docstring), and the worker CLI takes the last value
            extra_args += ["--nthreads", "1"]
        kwargs: dict[str, Any] = {
            "cores": cores,
            "processes": processes,
            "job_script_prologue": prologue,
            "worker_extra_args": extra_args,
            "scheduler_options": {"dashboard_address": config.dashboard_address},
        }
        for key, value in (
            ("memory", config.memory),
            ("walltime", config.walltime),
            ("queue", config.queue),
        ):
            if value is not None:
                kwargs[key] = value
        if config.job_directives:
            kwargs["job_extra_directives"] = list(config.job_directives)
        if config.kind == "slurm":
            cls: Any = SLURMCluster
            if config.account is not None:
                kwargs["account"] = config.account
        else:
            cls = OARCluster
            if config.account is not None:
                kwargs["project"] = config.account
            if config.memory_per_core_property is not None:
                kwargs["memory_per_core_property_name"] = config.memory_per_core_property
        try:
            return cls(**kwargs), (cores, processes, threads)
        except ValueError as exc:  # jobqueue's message names the missing setting
            raise ConfigError(f"--cluster {config.kind}: {exc}") from None


def job_script(config: ClusterConfig) -> str:
    """The batch script one job of ``config`` would run (nothing is submitted)."""
    cluster = make_jobqueue_cluster(dataclasses.replace(config, dashboard_address=None))
    try:
        return str(cluster.job_script())
    finally:
        cluster.close()


def _scheduler_settings(config: ClusterConfig) -> dict[str, Any]:
    return {"distributed.scheduler.allowed-failures": config.retries}


@dataclass(frozen=True, kw_only=True)
class ClusterInfo:
    """Where a run's scenes run, for the user: ``description`` reads after "scenes run"."""

    description: str
    dashboard: str | None


def _dashboard(client: Client) -> str | None:
    try:
        import bokeh  # noqa: F401  (the dashboard is served only where bokeh is installed)
    except ImportError:
        return None
    link = client.dashboard_link
    return str(link) if link else None


def _join(address: str) -> tuple[Client, str]:
    from distributed import Client

    try:
        client = Client(address, timeout="30s")
    except OSError as exc:
        raise ConfigError(
            f"no Dask scheduler answers at {address} ({exc}); start one (`dask scheduler`) "
            "or check the address"
        ) from None
    allowed, workers, threads = client.run_on_scheduler(
        lambda dask_scheduler: (
            dask_scheduler.allowed_failures,
            len(dask_scheduler.workers),
            sorted({ws.nthreads for ws in dask_scheduler.workers.values()}),
        )
    )
    if any(t > 1 for t in threads):
        log.warning(
            "workers with several threads run several scenes at once, whose numba kernels "
            "compete for the same cores; start them with --nthreads 1"
        )
    return client, (
        f"on the Dask cluster at {address}: {workers} workers now, threads per worker "
        f"{threads or '-'}, reruns after a worker death: {allowed} (the scheduler's "
        "allowed-failures)"
    )


def _threads(count: int) -> str:
    return f"{count} numba thread" + ("s" if count != 1 else "")


def _start_local(config: ClusterConfig) -> tuple[Client, Any, str]:
    import dask
    from distributed import Client, LocalCluster

    threads = _local_threads(config.workers)
    env = worker_environment(threads, config.numba_cache_dir)
    # the nanny sets these before it spawns a worker, so they hold for whatever the worker
    # imports first (numba and malloc read them once); env= would come too late
    pre_spawn = {f"distributed.nanny.pre-spawn-environ.{k}": v for k, v in env.items()}
    with dask.config.set(pre_spawn):
        cluster = LocalCluster(
            n_workers=config.workers,
            threads_per_worker=1,
            processes=True,
            memory_limit=config.memory or "auto",
            dashboard_address=config.dashboard_address,
        )
    return (
        Client(cluster),
        cluster,
        f"on a local Dask cluster of {config.workers} worker processes (1 scene and "
        f"{_threads(threads)} each)",
    )


def _start_jobs(config: ClusterConfig) -> tuple[Client, Any, str]:
    from distributed import Client

    cluster, (cores, processes, threads) = _jobqueue_cluster(config)
    cluster.scale(jobs=config.jobs)
    return (
        Client(cluster),
        cluster,
        f"on {config.jobs} {config.kind.upper()} jobs of {cores} cores, {processes} workers each "
        f"({_threads(threads)} per worker); workers join as the jobs start",
    )


@contextlib.contextmanager
def open_cluster(
    config: ClusterConfig, *, on_info: Callable[[ClusterInfo], None] | None = None
) -> Iterator[Client | None]:
    """A Dask client for ``config`` (None when the scenes run in this process); the cluster
    this starts (local workers, batch jobs) is closed on exit, a joined one is left running.

    Raises:
        ConfigError: no scheduler at ``config.scheduler``; jobqueue missing or misconfigured.
    """
    if config.in_process:
        if on_info:
            on_info(ClusterInfo(description="in this process (--workers 1)", dashboard=None))
        yield None
        return
    import dask
    import distributed  # noqa: F401  (its config is loaded on import: set it only after)

    cluster: Any = None
    saved = dict(os.environ)  # local nannies write their workers' variables into it
    with dask.config.set(_scheduler_settings(config)):
        if config.scheduler is not None:
            client, text = _join(config.scheduler)
        elif config.kind == "local":
            client, cluster, text = _start_local(config)
        else:
            client, cluster, text = _start_jobs(config)
    try:
        if on_info:
            on_info(ClusterInfo(description=text, dashboard=_dashboard(client)))
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
        os.environ.clear()
        os.environ.update(saved)
