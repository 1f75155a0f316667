"""A preprocessing run: plan the scenes from the tables, create or resume the store, run
every scene task (in process or on a Dask cluster, :mod:`.cluster`) and report what happened.

Only this client creates the store, writes its metadata and commits the root attributes;
the scene tasks write their own chunks and scene groups (:mod:`.scene_task`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from data_schemas import v1
from dogm_pipeline.errors import ConfigError, PreprocessError, StoreError
from dogm_pipeline.preprocess.cluster import ClusterConfig, ClusterInfo, open_cluster
from dogm_pipeline.preprocess.config import PreprocessConfig
from dogm_pipeline.preprocess.execution import TaskOutcome, TaskRunner
from dogm_pipeline.preprocess.scene_task import (
    SceneResult,
    SceneTask,
    cached_reader,
    process_scene,
)
from dogm_pipeline.provenance import code_version
from dogm_pipeline.sensors import NuScenesReader
from dogm_pipeline.storage import (
    check_compatible,
    check_out_path,
    check_overwrite,
    create_store,
    is_empty_folder,
    not_a_store,
    remove_stale_partials,
    scene_is_committed,
    scene_is_finished,
    update_root_attributes,
    window_flags,
)


@dataclass(frozen=True, kw_only=True)
class PreprocessSummary:
    """Outcome of a run."""

    store: str
    results: tuple[SceneResult, ...]
    seconds: float

    @property
    def failed(self) -> tuple[SceneResult, ...]:
        return tuple(r for r in self.results if r.status == "failed")

    @property
    def seconds_per_scene_second(self) -> float | None:
        """Processing seconds (summed over the written scenes) per second of scene."""
        written = [r for r in self.results if r.status == "written"]
        scene_s = sum(r.scene_seconds for r in written)
        return sum(r.seconds for r in written) / scene_s if scene_s else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "store": self.store,
            "seconds": self.seconds,
            "seconds_per_scene_second": self.seconds_per_scene_second,
            "written": [r.name for r in self.results if r.status == "written"],
            "skipped": {r.name: r.reason for r in self.results if r.status == "skipped"},
            "failed": {r.name: r.reason for r in self.results if r.status == "failed"},
            "workers": {r.name: r.worker for r in self.results if r.worker},
            "retried": {r.name: r.worker_deaths for r in self.results if r.worker_deaths},
        }


def prepare_store(
    out: Path,
    dataroot: Path,
    attributes: dict[str, Any],
    plans: Sequence[v1.SceneEntry],
    *,
    overwrite: bool,
) -> None:
    """Create the store ``out``, replace it (``overwrite``) or check that it can be resumed,
    before any scene runs.

    Raises:
        StoreError: ``out`` is, contains or lies inside the dataroot; ``overwrite`` of
            anything but a dogm-flow store; resuming what is not a store or another store.
    """
    check_out_path(out, dataroot)
    if not out.exists() or is_empty_folder(out):
        create_store(out, plans, attributes)
    elif overwrite:
        check_overwrite(out, dataroot)
        create_store(out, plans, attributes)
    else:
        problem = not_a_store(out)
        if problem is not None:
            raise StoreError(
                f"--out {out} is not a dogm-flow store ({problem}); choose another --out"
            )
        check_compatible(out, attributes, plans)


def plan_scenes(reader: NuScenesReader, names: Sequence[str]) -> list[v1.SceneEntry]:
    """Window index ranges of the scenes, from the tables alone (before any filtering)."""
    plans, start = [], 0
    for name in names:
        k = len(reader.sample_tokens(name))
        n = v1.window_count(k)
        plans.append(
            v1.SceneEntry(
                name=name,
                split=reader.split_of_scene(name),
                keyframes=k,
                window_start=start,
                window_stop=start + n,
            )
        )
        start += n
    return plans


@dataclass
class ProgressHooks:
    """Callbacks of a run (the CLI draws progress bars with them), all called in the calling
    thread; all optional. ``worker`` is a worker's address or ``this process``."""

    on_cluster: Callable[[ClusterInfo], None] | None = None
    on_plan: Callable[[list[v1.SceneEntry], list[str]], None] | None = None
    on_scene_start: Callable[[str, int, str], None] | None = None
    on_sweep: Callable[[str, int, int], None] | None = None
    on_scene_done: Callable[[SceneResult], None] | None = None


def _dispatch(hooks: ProgressHooks, worker: str, event: tuple[Any, ...]) -> None:
    kind = event[0]
    if kind == "start" and hooks.on_scene_start:
        hooks.on_scene_start(event[1], event[2], worker)
    elif kind == "sweep" and hooks.on_sweep:
        hooks.on_sweep(event[1], event[2], event[3])


def _scene_result(outcome: TaskOutcome[SceneResult]) -> SceneResult:
    if outcome.result is None:
        return SceneResult(
            name=outcome.name,
            status="failed",
            reason=outcome.error,
            worker=outcome.worker,
            worker_deaths=outcome.worker_deaths,
        )
    return dataclasses.replace(
        outcome.result, worker=outcome.worker, worker_deaths=outcome.worker_deaths
    )


def preprocess(
    dataroot: Path,
    version: str,
    out: Path,
    config: PreprocessConfig,
    *,
    scenes: Sequence[str] | None = None,
    keep_going: bool = False,
    overwrite: bool = False,
    cluster: ClusterConfig | None = None,
    hooks: ProgressHooks | None = None,
    semantics_device: str = "cpu",
    semantics_batch_size: int = 4,
) -> PreprocessSummary:
    """Preprocess scenes of a dataroot into the store ``out``; resumes an existing store.

    The scenes run where ``cluster`` says (default: in this process); a local cluster gets
    no more workers than there are scenes to do.

    ``semantics_device`` and ``semantics_batch_size``: where and how a learned semantics
    source (``lss``) runs its model (they do not change the store's content beyond
    floating-point noise, so the config does not record them).

    Raises:
        DataRootError: bad dataroot or version.
        StoreError: ``out`` holds a store of another schema version, config, source or scene
            list (pass ``overwrite``).
        PreprocessError: a scene failed and ``keep_going`` is false (finished scenes stay).
    """
    t0 = time.perf_counter()
    cluster = cluster or ClusterConfig()
    hooks = hooks or ProgressHooks()
    if semantics_batch_size < 1:
        raise ConfigError(f"the semantics batch size must be >= 1, got {semantics_batch_size}")
    reader = cached_reader(str(Path(dataroot).expanduser().resolve()), version)
    known = reader.scene_names()
    names = list(scenes) if scenes else known
    missing = [n for n in names if n not in known]
    if missing:
        raise ConfigError(f"scenes {missing} are not in {version} at {dataroot}; see `dogm info`")
    config.check_runnable()
    plans = plan_scenes(reader, names)
    attrs = {
        "config": config.to_dict(),
        "source": {"dataroot": str(reader.dataroot), "version": version},
        "code_version": code_version(),
    }
    out = Path(out)
    prepare_store(out, reader.dataroot, attrs, plans, overwrite=overwrite)
    remove_stale_partials(out)
    flags = window_flags(out)
    results: list[SceneResult] = []
    todo: list[v1.SceneEntry] = []
    for p in plans:
        if scene_is_finished(out, p, flags):
            results.append(
                SceneResult(
                    name=p.name,
                    status="skipped",
                    windows=p.num_windows,
                    reason="already in the store (finished by an earlier run)",
                )
            )
        else:
            todo.append(p)
    if hooks.on_plan:
        hooks.on_plan(plans, [p.name for p in todo])

    def task(p: v1.SceneEntry, progress: Any) -> SceneTask:
        return SceneTask(
            dataroot=str(reader.dataroot),
            version=version,
            store=str(out),
            plan=p,
            config=config,
            semantics_device=semantics_device,
            semantics_batch_size=semantics_batch_size,
            progress=progress,
        )

    def finish(result: SceneResult) -> None:
        results.append(result)
        if hooks.on_scene_done:
            hooks.on_scene_done(result)
        if result.status == "failed" and not keep_going:
            raise PreprocessError(
                f"scene {result.name} failed: {result.reason} (use --keep-going to skip it)"
            )

    try:
        if todo:
            with open_cluster(cluster.for_tasks(len(todo)), on_info=hooks.on_cluster) as client:
                runner = TaskRunner(client, on_event=lambda w, e: _dispatch(hooks, w, e))
                tasks = [task(p, runner.progress) for p in todo]
                todo_names = [p.name for p in todo]
                with contextlib.closing(
                    runner.run(process_scene, tasks, todo_names, label="preprocess")
                ) as outcomes:
                    for outcome in outcomes:
                        finish(_scene_result(outcome))
    finally:
        summary = PreprocessSummary(
            store=str(out), results=tuple(results), seconds=time.perf_counter() - t0
        )
        update_root_attributes(out, {"last_run": summary.to_dict()})
    return summary


def scene_status(out: Path, plans: Sequence[v1.SceneEntry]) -> dict[str, str]:
    """``finished``, ``committed`` (windows pending) or ``missing`` per scene."""
    flags = window_flags(out)
    return {
        p.name: "finished"
        if scene_is_finished(out, p, flags)
        else "committed"
        if scene_is_committed(out, p)
        else "missing"
        for p in plans
    }
