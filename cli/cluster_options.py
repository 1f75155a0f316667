"""The options of ``dogm preprocess`` and ``dogm regen-flow`` that say where the scenes run
(:class:`~dogm_pipeline.preprocess.cluster.ClusterConfig`), declared once.

:func:`cluster_options` adds them to a command's signature (typer reads it) and hands the
command one ``cluster`` argument built from them; ``--job-script`` prints the batch script
of ``--cluster slurm|oar`` and exits without running anything.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import typer

from cli.common import err_console

F = TypeVar("F", bound=Callable[..., Any])

_PANEL = "Where the scenes run (Dask)"


def _option(default: Any, *names: str, help: str) -> Any:
    return typer.Option(default, *names, help=help, rich_help_panel=_PANEL)


#: (parameter, annotation, typer option) of every cluster option
_PARAMETERS: tuple[tuple[str, Any, Any], ...] = (
    (
        "workers",
        int,
        _option(
            1, "--workers", help="Local worker processes, one scene each; 1 runs in this process."
        ),
    ),
    (
        "scheduler",
        str | None,
        _option(None, "--scheduler", help="Join the Dask cluster at tcp://HOST:PORT."),
    ),
    (
        "cluster_kind",
        str,
        _option("local", "--cluster", help="local, or slurm / oar batch jobs (dask-jobqueue)."),
    ),
    ("jobs", int, _option(1, "--jobs", help="Batch jobs to submit (slurm, oar).")),
    ("cores", int | None, _option(None, "--cores", help="CPU cores per job (slurm, oar).")),
    (
        "processes",
        int | None,
        _option(None, "--processes", help="Worker processes per job (default: --cores)."),
    ),
    (
        "memory",
        str | None,
        _option(
            None,
            "--memory",
            help="Memory per job (slurm, oar) or per local worker, e.g. 16GiB.",
        ),
    ),
    ("walltime", str | None, _option(None, "--walltime", help="Job time limit, HH:MM:SS.")),
    ("queue", str | None, _option(None, "--queue", help="SLURM partition or OAR queue.")),
    (
        "account",
        str | None,
        _option(None, "--account", help="SLURM account or OAR project."),
    ),
    (
        "job_directives",
        list[str] | None,
        _option(
            None,
            "--job-directive",
            help="Extra job-script directive without its #SBATCH/#OAR prefix (repeat).",
        ),
    ),
    (
        "jobqueue_config",
        Path | None,
        _option(None, "--jobqueue-config", help="YAML file of dask-jobqueue settings."),
    ),
    (
        "memory_per_core_property",
        str | None,
        _option(
            None,
            "--memory-per-core-property",
            help="OAR node property of memory per core (MiB), e.g. memcore.",
        ),
    ),
    (
        "retries",
        int,
        _option(2, "--retries", help="Reruns of a scene whose worker died, then it fails."),
    ),
    (
        "numba_cache",
        Path | None,
        _option(
            None,
            "--numba-cache",
            help="NUMBA_CACHE_DIR of the workers (a folder all of them can write).",
        ),
    ),
    (
        "print_job_script",
        bool,
        _option(False, "--job-script", help="Print the slurm/oar job script and exit."),
    ),
)


def _build(values: dict[str, Any]) -> Any:
    from dogm_pipeline.preprocess.cluster import ClusterConfig

    return ClusterConfig(
        kind=values["cluster_kind"],
        workers=values["workers"],
        scheduler=values["scheduler"],
        jobs=values["jobs"],
        cores=values["cores"],
        processes=values["processes"],
        memory=values["memory"],
        walltime=values["walltime"],
        queue=values["queue"],
        account=values["account"],
        job_directives=tuple(values["job_directives"] or ()),
        jobqueue_config=values["jobqueue_config"],
        memory_per_core_property=values["memory_per_core_property"],
        retries=values["retries"],
        numba_cache_dir=values["numba_cache"],
    )


def cluster_options(fn: F) -> F:
    """Give command ``fn`` (which takes ``cluster: ClusterConfig``) the cluster options."""
    signature = inspect.signature(fn)
    own = [p for p in signature.parameters.values() if p.name != "cluster"]
    added = [
        inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=option, annotation=kind)
        for name, kind, option in _PARAMETERS
    ]

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        values = {name: kwargs.pop(name) for name, _, _ in _PARAMETERS}
        cluster = _build(values)
        if values["print_job_script"]:
            from dogm_pipeline.errors import ConfigError
            from dogm_pipeline.preprocess.cluster import job_script

            if cluster.kind == "local":
                raise ConfigError("--job-script needs --cluster slurm or oar")
            typer.echo(job_script(cluster))
            raise typer.Exit()
        return fn(*args, cluster=cluster, **kwargs)

    wrapper.__signature__ = signature.replace(parameters=own + added)  # type: ignore[attr-defined]
    wrapper.__annotations__ = {
        **{k: v for k, v in fn.__annotations__.items() if k != "cluster"},
        **{name: kind for name, kind, _ in _PARAMETERS},
    }
    return wrapper  # type: ignore[return-value]


def print_cluster_info(info: Any) -> None:
    """One line on stderr: where the scenes run, and the dashboard link when there is one."""
    dashboard = f"; dashboard {info.dashboard}" if info.dashboard else ""
    err_console.print(f"scenes run {info.description}{dashboard}", highlight=False)


def where(worker: str) -> str:
    """``on tcp://...`` or ``in this process``."""
    from dogm_pipeline.preprocess.execution import IN_PROCESS

    return "in this process" if worker == IN_PROCESS else f"on {worker}" if worker else ""
