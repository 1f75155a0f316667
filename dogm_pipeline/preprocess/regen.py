"""``dogm regen-flow``: recompute the ground truth of a store from the annotations (no filter)
and swap the new arrays in atomically (the staging protocol of :mod:`dogm_pipeline.storage.regen`).

Scene by scene, in process or on a Dask cluster (:mod:`.cluster`): every scene task writes
its own staged chunks; this client alone begins the staging, swaps it in once every scene
is staged and writes the root attributes. A failed scene leaves the store as it was.
"""

from __future__ import annotations

import contextlib
import json
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from data_schemas import v1
from dogm_pipeline.errors import PreprocessError, StoreError
from dogm_pipeline.ground_truth import GroundTruthConfig
from dogm_pipeline.preprocess.assembly import scene_truth_arrays, window_truth, window_truth_arrays
from dogm_pipeline.preprocess.cluster import ClusterConfig, ClusterInfo, open_cluster
from dogm_pipeline.preprocess.config import PreprocessConfig
from dogm_pipeline.preprocess.execution import TaskOutcome, TaskRunner
from dogm_pipeline.preprocess.scene_task import cached_reader, failure_reason
from dogm_pipeline.storage import (
    integrity_problems,
    read_root_attributes,
    read_scene_grids,
    scene_is_committed,
    window_flags,
)
from dogm_pipeline.storage.regen import (
    GROUND_TRUTH_ARRAYS,
    SCENE_GROUND_TRUTH_ARRAYS,
    begin_staging,
    check_staging_owner,
    commit_staging,
    finish_interrupted_swap,
    open_staging,
    stage_scene,
    staged_checksums,
    write_staged,
)

#: Problems listed in the error of a store that regen-flow refuses.
_LISTED_PROBLEMS = 3


def check_store_readable(store: Path) -> None:
    """Read every chunk that regen-flow keeps (the DOGMs, poses, tokens...) of every
    committed scene before regenerating: a damaged one must not be carried along unseen.
    Chunks of the arrays it rewrites may be damaged: they are replaced whole.

    Raises:
        StoreError: naming the first damaged chunks and how to see them all.
    """
    rewritten = [f"{v1.WINDOWS_GROUP}/{n}" for n in GROUND_TRUTH_ARRAYS]
    rewritten += [f"{v1.SCENES_GROUP}/*/{n}" for n in SCENE_GROUND_TRUTH_ARRAYS]
    errors = [p for p in integrity_problems(store, read=True, skip=rewritten) if p.is_error]
    if errors:
        listed = "; ".join(str(p) for p in errors[:_LISTED_PROBLEMS])
        more = (
            f" (and {len(errors) - _LISTED_PROBLEMS} more)"
            if len(errors) > _LISTED_PROBLEMS
            else ""
        )
        raise StoreError(
            f"store {store} has damaged chunks, regen-flow refused: {listed}{more}; see "
            f"dogm validate --deep {store}"
        )


@dataclass(frozen=True, kw_only=True)
class RegenTask:
    """The ground truth of one scene to recompute: picklable, everything a worker needs.

    Attributes:
        windows: store indices of the scene's complete windows (the others stay unwritten).
        committed: the scene group is in the store (its filter-frame grids are recomputed).
        run_id: the run that owns the staging (the task writes nothing into another's).
    """

    dataroot: str
    version: str
    store: str
    plan: v1.SceneEntry
    ground_truth: GroundTruthConfig
    windows: tuple[int, ...]
    committed: bool
    run_id: str


@dataclass(frozen=True, kw_only=True)
class RegenResult:
    """What happened to one scene; ``reason`` is set when it failed."""

    name: str
    windows: int = 0
    seconds: float = 0.0
    reason: str = ""
    detail: str = ""


def regen_scene(task: RegenTask) -> RegenResult:
    """Stage the recomputed ground truth of one scene (safe to run twice)."""
    t0 = time.perf_counter()
    p, store = task.plan, Path(task.store)
    try:
        reader = cached_reader(task.dataroot, task.version)
        tokens = reader.sample_tokens(p.name)
        if len(tokens) != p.keyframes:
            raise PreprocessError(
                f"scene {p.name} has {len(tokens)} keyframes in {task.dataroot}, the store "
                f"{p.keyframes}"
            )
        scene = reader.scene(p.name, lidar_rate="keyframes")
        staging = open_staging(store, task.run_id)
        if task.committed:
            grids = read_scene_grids(store, p.name)
            stage_scene(store, p.name, scene_truth_arrays(scene, grids, task.ground_truth))
        for index in task.windows:
            check_staging_owner(store, task.run_id)
            truth = window_truth(scene, index - p.window_start, task.ground_truth)
            write_staged(staging, index, window_truth_arrays(truth))
        return RegenResult(name=p.name, windows=len(task.windows), seconds=time.perf_counter() - t0)
    except Exception as exc:  # reported by the client, which then leaves the store as it was
        return RegenResult(
            name=p.name,
            seconds=time.perf_counter() - t0,
            reason=failure_reason(exc, task.store),
            detail=traceback.format_exc(),
        )


@dataclass(frozen=True, kw_only=True)
class RegenSummary:
    """Outcome of :func:`regen_flow`; ``retried`` maps a scene to its workers' deaths."""

    store: str
    windows: int
    scenes: int
    flow_mode: str
    seconds: float
    retried: dict[str, int]


def regen_flow(
    store: Path,
    dataroot: Path,
    version: str,
    *,
    flow_mode: str | None = None,
    cluster: ClusterConfig | None = None,
    on_cluster: Callable[[ClusterInfo], None] | None = None,
    on_scene: Callable[[TaskOutcome[RegenResult], int, int], None] | None = None,
) -> RegenSummary:
    """Recompute the ground truth of every complete window and committed scene.

    Args:
        cluster: where the scene tasks run (default: in this process).
        on_cluster: called once with what the run is connected to.
        on_scene: called with each scene's outcome, the scenes done and their total.

    Raises:
        StoreError: not a store of this schema version.
        PreprocessError: a scene failed (e.g. the dataroot's tables no longer match the
            store's windows); the store is unchanged.
    """
    t0 = time.perf_counter()
    store = Path(store)
    cluster = cluster or ClusterConfig()
    read_root_attributes(store)  # a store of this schema version, before touching it
    finish_interrupted_swap(store)  # an interrupted run's swap first, then the check
    check_store_readable(store)
    attrs = read_root_attributes(store)
    gt_cfg = PreprocessConfig.from_dict(attrs.config).ground_truth
    if flow_mode is not None:
        gt_cfg = GroundTruthConfig.from_dict({**gt_cfg.to_dict(), "flow_mode": flow_mode})
    root = str(Path(dataroot).expanduser().resolve())
    cached_reader(root, version)  # a bad dataroot fails here, before any cluster starts
    flags = window_flags(store)
    run_id = uuid.uuid4().hex
    begin_staging(store, int(flags.size), run_id)
    tasks = []
    for p in attrs.scenes:
        windows = tuple(i for i in range(p.window_start, p.window_stop) if flags[i])
        committed = scene_is_committed(store, p)
        if committed or windows:
            tasks.append(
                RegenTask(
                    dataroot=root,
                    version=version,
                    store=str(store),
                    plan=p,
                    ground_truth=gt_cfg,
                    windows=windows,
                    committed=committed,
                    run_id=run_id,
                )
            )
    done, retried = 0, {}
    if tasks:
        with open_cluster(cluster.for_tasks(len(tasks)), on_info=on_cluster) as client:
            runner = TaskRunner(client)
            names = [t.plan.name for t in tasks]
            with contextlib.closing(
                runner.run(regen_scene, tasks, names, label="regen-flow")
            ) as outcomes:
                for i, outcome in enumerate(outcomes, start=1):
                    if on_scene:
                        on_scene(outcome, i, len(tasks))
                    if outcome.worker_deaths:
                        retried[outcome.name] = outcome.worker_deaths
                    result = outcome.result
                    reason = outcome.error if result is None else result.reason
                    if result is None or result.reason:
                        raise PreprocessError(
                            f"scene {outcome.name} failed: {reason}; the store is unchanged"
                        )
                    done += result.windows
    checksums = {
        t.plan.name: staged_checksums(store, t.plan)
        for t in tasks
        if t.committed and _has_checksums(store, t.plan.name)
    }
    # only the ground-truth section changes; the other sections stay as the store recorded
    # them (a round trip through the config classes would fill in the defaults of fields
    # added since, e.g. a filter setting the stored DOGMs were not made with)
    stored = dict(attrs.config)
    stored["ground_truth"] = gt_cfg.to_dict()
    commit_staging(store, checksums=checksums, root_attributes={"config": stored})
    return RegenSummary(
        store=str(store),
        windows=done,
        scenes=len(attrs.scenes),
        flow_mode=gt_cfg.flow_mode,
        seconds=time.perf_counter() - t0,
        retried=retried,
    )


def _has_checksums(store: Path, scene: str) -> bool:
    meta = store / v1.SCENES_GROUP / scene / "zarr.json"
    return v1.CHECKSUM_ATTRIBUTE in (json.loads(meta.read_text()).get("attributes") or {})
