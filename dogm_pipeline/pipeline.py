"""Preprocessing: dataroot -> schema-v1 store. Wires the stages; holds no math.

The window layout follows from the tables before any filtering (scene -> window index range),
so every scene is an independent task that writes disjoint chunks: :func:`process_scene` is a
pure top-level function of a picklable :class:`SceneTask`, run here in a process pool and
later on Dask unchanged.
"""

from __future__ import annotations

import json
import subprocess
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from dogm_pipeline.allocentric import AllocentricConfig, window_count, window_inputs
from dogm_pipeline.errors import ConfigError, DogmError
from dogm_pipeline.filter import FilterConfig, run_scene
from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose, GridSpec
from dogm_pipeline.ground_truth import (
    GroundTruthConfig,
    ego_flat_pose,
    frame_ground_truth,
    vehicle_boxes,
    window_ground_truth,
)
from dogm_pipeline.semantics import SemanticsContext, make_semantics_source, semantics_source_names
from dogm_pipeline.sensors import NuScenesReader
from dogm_pipeline.sensors.records import SceneRecord
from dogm_pipeline.storage import (
    SceneArrays,
    ScenePlan,
    WindowArrays,
    begin_scene,
    check_compatible,
    commit_scene,
    create_store,
    open_windows,
    remove_stale_partials,
    scene_is_committed,
    scene_is_finished,
    update_root_attributes,
    window_flags,
    write_window,
)

LidarRate = Literal["auto", "sweeps", "keyframes"]


class PreprocessError(DogmError):
    """A scene failed (without --keep-going) or the request is inconsistent."""


@dataclass(frozen=True, kw_only=True)
class PreprocessConfig:
    """Everything that decides the content of a store (written into its attributes).

    Attributes:
        filter: the DOGM filter.
        ground_truth: vehicle classes, flow mode, coverage sampling, dynamic threshold.
        allocentric: resampling of the DOGMs into the window frame.
        semantics: name of the semantics source (``gt``, ``none``, or any registered one).
        lidar_rate: ``auto`` (sweeps where present), ``sweeps`` or ``keyframes``.
    """

    filter: FilterConfig = field(default_factory=FilterConfig)
    ground_truth: GroundTruthConfig = field(default_factory=GroundTruthConfig)
    allocentric: AllocentricConfig = field(default_factory=AllocentricConfig)
    semantics: str = "gt"
    lidar_rate: LidarRate = "auto"

    def __post_init__(self) -> None:
        if self.semantics not in semantics_source_names():
            raise ConfigError(
                f"semantics must be one of {list(semantics_source_names())}, got {self.semantics!r}"
            )
        if self.lidar_rate not in ("auto", "sweeps", "keyframes"):
            raise ConfigError(
                f"lidar_rate must be auto, sweeps or keyframes, got {self.lidar_rate!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        return {
            "filter": self.filter.to_dict(),
            "ground_truth": self.ground_truth.to_dict(),
            "allocentric": {"samples_per_side": self.allocentric.samples_per_side},
            "semantics": self.semantics,
            "lidar_rate": self.lidar_rate,
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> PreprocessConfig:
        """Inverse of :meth:`to_dict`; missing sections take their defaults."""
        unknown = sorted(
            set(data) - {"filter", "ground_truth", "allocentric", "semantics", "lidar_rate"}
        )
        if unknown:
            raise ConfigError(f"unknown preprocess config keys {unknown}")
        try:
            return PreprocessConfig(
                filter=FilterConfig.from_dict(data["filter"])
                if "filter" in data
                else FilterConfig(),
                ground_truth=GroundTruthConfig.from_dict(data.get("ground_truth", {})),
                allocentric=AllocentricConfig(**data.get("allocentric", {})),
                semantics=data.get("semantics", "gt"),
                lidar_rate=data.get("lidar_rate", "auto"),
            )
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"bad preprocess config: {exc}") from None

    @staticmethod
    def from_file(path: Path) -> PreprocessConfig:
        """A config from a JSON file of :meth:`to_dict` form (sections may be partial)."""
        try:
            data = json.loads(Path(path).read_text())
        except FileNotFoundError:
            raise ConfigError(f"config file {path} does not exist") from None
        except json.JSONDecodeError as exc:
            raise ConfigError(f"config file {path} is not valid JSON: {exc}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"config file {path} must hold a JSON object")
        return PreprocessConfig.from_dict(data)


@dataclass(frozen=True, kw_only=True)
class SceneTask:
    """One scene to preprocess: picklable, everything a worker needs."""

    dataroot: str
    version: str
    store: str
    plan: ScenePlan
    config: dict[str, Any]
    #: a queue-like object with put() for progress events, or None
    progress: Any = None


@dataclass(frozen=True, kw_only=True)
class SceneResult:
    """What happened to one scene."""

    name: str
    status: Literal["written", "skipped", "failed"]
    windows: int = 0
    sweeps: int = 0
    seconds: float = 0.0
    scene_seconds: float = 0.0
    reason: str = ""
    detail: str = ""


@dataclass(frozen=True, kw_only=True)
class PreprocessSummary:
    """Outcome of a run."""

    store: str
    results: tuple[SceneResult, ...]
    seconds: float

    @property
    def failed(self) -> tuple[SceneResult, ...]:
        return tuple(r for r in self.results if r.status == "failed")

    def to_dict(self) -> dict[str, Any]:
        return {
            "store": self.store,
            "seconds": self.seconds,
            "written": [r.name for r in self.results if r.status == "written"],
            "skipped": {r.name: r.reason for r in self.results if r.status == "skipped"},
            "failed": {r.name: r.reason for r in self.results if r.status == "failed"},
        }


_READERS: dict[tuple[str, str], NuScenesReader] = {}


def _reader(dataroot: str, version: str) -> NuScenesReader:
    """One reader per process (the devkit loads the tables once)."""
    key = (dataroot, version)
    if key not in _READERS:
        _READERS[key] = NuScenesReader(dataroot, version)
    return _READERS[key]


def _emit(task: SceneTask, *event: Any) -> None:
    if task.progress is not None:
        task.progress.put(event)


def _pose_array(p: FlatPose) -> list[float]:
    return [p.x_m, p.y_m, p.yaw_rad]


def _object(values: Sequence[str]) -> np.ndarray:
    out = np.empty(len(values), dtype=object)
    out[:] = list(values)
    return out


def build_window(
    scene: SceneRecord,
    frames: Sequence[Any],
    window_in_scene: int,
    config: PreprocessConfig,
    semantics: Any,
) -> WindowArrays:
    """Arrays of window ``window_in_scene`` of a scene from its DOGM frames (one per keyframe)."""
    kf = scene.keyframes[window_in_scene : window_in_scene + 7]
    present = ego_flat_pose(kf[2])
    sem = [semantics(scene, window_in_scene + j, OUTPUT_GRID, present) for j in range(3)]
    inputs = window_inputs(
        frames[window_in_scene : window_in_scene + 3], present, sem, config.allocentric
    )
    gt = window_ground_truth(kf, OUTPUT_GRID, config.ground_truth)
    return WindowArrays(
        inputs=inputs,
        vehicle=gt.vehicle,
        flow=gt.flow,
        flow_valid=gt.flow_valid,
        instance=gt.instance,
        instance_dynamic=gt.instance_dynamic,
        instance_token=gt.instance_tokens,
        sample_token=_object([k.sample_token for k in kf]),
        timestamp_us=np.array([k.timestamp_us for k in kf], np.int64),
        frame_pose=np.array([_pose_array(ego_flat_pose(k)) for k in kf], np.float64),
    )


def scene_instance_tokens(scene: SceneRecord, config: GroundTruthConfig) -> list[str]:
    """Vehicle instance tokens of a scene in order of first appearance (id = index + 1)."""
    tokens: list[str] = []
    for k in scene.keyframes:
        for t in vehicle_boxes(k.boxes, config.categories).instance_tokens:
            if t not in tokens:
                tokens.append(t)
    return tokens


def scene_frame_truth(
    scene: SceneRecord, grids: Sequence[tuple[GridSpec, FlatPose]], config: GroundTruthConfig
) -> tuple[list[str], list[Any]]:
    """Scene instance tokens and each keyframe's ground truth on its filter grid."""
    tokens = scene_instance_tokens(scene, config)
    ids = {t: i + 1 for i, t in enumerate(tokens)}
    truths = [
        frame_ground_truth(k, g, pose, ids, config)
        for k, (g, pose) in zip(scene.keyframes, grids, strict=True)
    ]
    return tokens, truths


def _scene_ground_truth(
    store: Path, scene: SceneRecord, config: GroundTruthConfig
) -> dict[str, Any]:
    """Recomputed vehicle/instance/instance_token of a committed scene, on its stored grids."""
    from dogm_pipeline.storage import read_scene_grids

    tokens, truths = scene_frame_truth(scene, read_scene_grids(store, scene.name), config)
    return {
        "vehicle": np.stack([t.vehicle for t in truths]).astype(np.float16),
        "instance": np.stack([t.instance for t in truths]),
        "instance_token": _object(tokens),
    }


def build_scene_arrays(
    scene: SceneRecord, frames: Sequence[Any], config: PreprocessConfig
) -> SceneArrays:
    """Full-resolution per-keyframe arrays of a scene in the filter's frame."""
    tokens, truths = scene_frame_truth(
        scene, [(f.grid, f.grid_pose) for f in frames], config.ground_truth
    )
    grid = frames[0].grid if frames else config.filter.grid
    return SceneArrays(
        states=np.stack([f.states for f in frames]).astype(np.float16),
        velocity=np.stack([f.velocity for f in frames]).astype(np.float16),
        velocity_cov=np.stack([f.velocity_cov for f in frames]).astype(np.float16),
        velocity_valid=np.stack([f.velocity_valid for f in frames]),
        vehicle=np.stack([t.vehicle for t in truths]).astype(np.float16),
        instance=np.stack([t.instance for t in truths]),
        instance_token=_object(tokens),
        grid_pose=np.array([_pose_array(f.grid_pose) for f in frames], np.float64).reshape(-1, 3),
        ego_pose=np.array(
            [_pose_array(ego_flat_pose(k)) for k in scene.keyframes], np.float64
        ).reshape(-1, 3),
        timestamp_us=np.array([k.timestamp_us for k in scene.keyframes], np.int64),
        sample_token=_object([k.sample_token for k in scene.keyframes]),
        attributes={
            "grid_size_cells": grid.size_cells,
            "grid_resolution_m": grid.resolution_m,
            "lidar_rate": scene.lidar_rate,
            "num_lidar_sweeps": len(scene.lidar),
        },
    )


def process_scene(task: SceneTask) -> SceneResult:
    """Filter one scene, make its windows and commit it to the store (see storage)."""
    t0 = time.perf_counter()
    name = task.plan.name
    try:
        config = PreprocessConfig.from_dict(task.config)
        reader = _reader(task.dataroot, task.version)
        scene = reader.scene(name, lidar_rate=config.lidar_rate)
        if len(scene.keyframes) != task.plan.keyframes:
            raise PreprocessError(
                f"scene {name} has {len(scene.keyframes)} keyframes, the store planned {task.plan.keyframes}; "
                "the tables changed since the store was made: pass --overwrite"
            )
        _emit(task, "start", name, len(scene.lidar))
        frames = run_scene(
            scene, config.filter, on_sweep=lambda i, n: _emit(task, "sweep", name, i + 1, n)
        )
        semantics = make_semantics_source(
            config.semantics,
            SemanticsContext(
                dataroot=Path(task.dataroot), version=task.version, ground_truth=config.ground_truth
            ),
        )
        store = Path(task.store)
        begin_scene(store, task.plan)
        group = open_windows(store)
        for w in range(task.plan.num_windows):
            write_window(
                group, task.plan.window_start + w, build_window(scene, frames, w, config, semantics)
            )
            _emit(task, "window", name, w + 1, task.plan.num_windows)
        commit_scene(store, task.plan, build_scene_arrays(scene, frames, config))
        duration = (
            (scene.keyframes[-1].timestamp_us - scene.keyframes[0].timestamp_us) * 1e-6
            if scene.keyframes
            else 0.0
        )
        return SceneResult(
            name=name,
            status="written",
            windows=task.plan.num_windows,
            sweeps=len(scene.lidar),
            seconds=time.perf_counter() - t0,
            scene_seconds=duration,
        )
    except Exception as exc:  # reported per scene; --keep-going decides whether to go on
        reason = str(exc) if isinstance(exc, DogmError) else f"{type(exc).__name__}: {exc}"
        return SceneResult(
            name=name,
            status="failed",
            seconds=time.perf_counter() - t0,
            reason=reason,
            detail=traceback.format_exc(),
        )


def plan_scenes(reader: NuScenesReader, names: Sequence[str]) -> list[ScenePlan]:
    """Window index ranges of the scenes, from the tables alone (before any filtering)."""
    plans, start = [], 0
    for name in names:
        k = len(reader.sample_tokens(name))
        n = window_count(k)
        plans.append(
            ScenePlan(
                name=name,
                split=reader.split_of_scene(name),
                keyframes=k,
                window_start=start,
                window_stop=start + n,
            )
        )
        start += n
    return plans


def code_version() -> str:
    """dogm-flow version and the git commit of this checkout (when known)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("dogm-flow")
    except PackageNotFoundError:
        v = "unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{v}+{commit}" if commit else v


@dataclass
class ProgressHooks:
    """Callbacks of a run (the CLI draws progress bars with them); all optional."""

    on_plan: Callable[[list[ScenePlan], list[str]], None] | None = None
    on_scene_start: Callable[[str, int], None] | None = None
    on_sweep: Callable[[str, int, int], None] | None = None
    on_scene_done: Callable[[SceneResult], None] | None = None


class _DirectQueue:
    """put() straight into the hooks (single-process runs)."""

    def __init__(self, hooks: ProgressHooks) -> None:
        self.hooks = hooks

    def put(self, event: tuple[Any, ...]) -> None:
        _dispatch(self.hooks, event)


def _dispatch(hooks: ProgressHooks, event: tuple[Any, ...]) -> None:
    kind = event[0]
    if kind == "start" and hooks.on_scene_start:
        hooks.on_scene_start(event[1], event[2])
    elif kind == "sweep" and hooks.on_sweep:
        hooks.on_sweep(event[1], event[2], event[3])


def preprocess(
    dataroot: Path,
    version: str,
    out: Path,
    config: PreprocessConfig,
    *,
    scenes: Sequence[str] | None = None,
    keep_going: bool = False,
    overwrite: bool = False,
    workers: int = 1,
    hooks: ProgressHooks | None = None,
) -> PreprocessSummary:
    """Preprocess scenes of a dataroot into the store ``out``; resumes an existing store.

    Raises:
        DataRootError: bad dataroot or version.
        StoreError: ``out`` holds a store of another schema version, config, source or scene
            list (pass ``overwrite``).
        PreprocessError: a scene failed and ``keep_going`` is false (finished scenes stay).
    """
    t0 = time.perf_counter()
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    hooks = hooks or ProgressHooks()
    reader = _reader(str(Path(dataroot).expanduser().resolve()), version)
    known = reader.scene_names()
    names = list(scenes) if scenes else known
    missing = [n for n in names if n not in known]
    if missing:
        raise ConfigError(f"scenes {missing} are not in {version} at {dataroot}; see `dogm info`")
    plans = plan_scenes(reader, names)
    attrs = {
        "config": config.to_dict(),
        "source": {"dataroot": str(reader.dataroot), "version": version},
        "code_version": code_version(),
    }
    out = Path(out)
    if out.exists() and not overwrite:
        check_compatible(out, attrs, plans)
    else:
        create_store(out, plans, attrs)
    remove_stale_partials(out)
    flags = window_flags(out)
    results: list[SceneResult] = []
    todo: list[ScenePlan] = []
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
    cfg = config.to_dict()

    def task(p: ScenePlan, progress: Any) -> SceneTask:
        return SceneTask(
            dataroot=str(reader.dataroot),
            version=version,
            store=str(out),
            plan=p,
            config=cfg,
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
        if workers == 1 or len(todo) <= 1:
            direct = _DirectQueue(hooks)
            for p in todo:
                finish(process_scene(task(p, direct)))
        else:
            _run_pool(todo, task, finish, hooks, workers)
    finally:
        summary = PreprocessSummary(
            store=str(out), results=tuple(results), seconds=time.perf_counter() - t0
        )
        update_root_attributes(out, {"last_run": summary.to_dict()})
    return summary


def _run_pool(
    todo: Sequence[ScenePlan],
    task: Callable[[ScenePlan, Any], SceneTask],
    finish: Callable[[SceneResult], None],
    hooks: ProgressHooks,
    workers: int,
) -> None:
    import multiprocessing as mp
    import queue as queue_mod

    ctx = mp.get_context("spawn")  # zarr and numba keep threads: never fork them
    with ctx.Manager() as manager:
        q = manager.Queue()
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            names = {pool.submit(process_scene, task(p, q)): p.name for p in todo}
            pending: set[Future[SceneResult]] = set(names)
            try:
                while pending:
                    done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    while True:
                        try:
                            _dispatch(hooks, q.get_nowait())
                        except queue_mod.Empty:
                            break
                    for f in done:
                        try:
                            result = f.result()
                        except BrokenProcessPool:
                            # a worker died (killed, out of memory): never drop it silently
                            result = SceneResult(
                                name=names[f],
                                status="failed",
                                reason="its worker process died (killed or out of memory?); "
                                "rerun to resume, with fewer --workers if memory is short",
                            )
                        finish(result)
            except BaseException:
                for f in pending:
                    f.cancel()
                raise


def scene_status(out: Path, plans: Sequence[ScenePlan]) -> dict[str, str]:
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


@dataclass(frozen=True, kw_only=True)
class RegenSummary:
    """Outcome of :func:`regen_flow`."""

    store: str
    windows: int
    scenes: int
    flow_mode: str
    seconds: float


def regen_flow(
    store: Path,
    dataroot: Path,
    version: str,
    *,
    flow_mode: str | None = None,
    on_window: Callable[[int, int], None] | None = None,
) -> RegenSummary:
    """Recompute the ground truth of every complete window from the annotations (no filter)
    and swap the arrays in atomically (see :mod:`dogm_pipeline.storage.regen`).

    Raises:
        StoreError: not a store of this schema version.
        PreprocessError: the dataroot's tables no longer match the store's windows.
    """
    from data_schemas import v1
    from dogm_pipeline.storage import read_root_attributes
    from dogm_pipeline.storage.regen import begin_staging, commit_staging, stage_scene, write_staged

    t0 = time.perf_counter()
    store = Path(store)
    attrs = read_root_attributes(store)
    if str(attrs.get("schema_version")) != v1.SCHEMA_VERSION:
        from dogm_pipeline.errors import StoreError

        raise StoreError(
            f"store {store} has schema version {attrs.get('schema_version')!r}, this code reads {v1.SCHEMA_VERSION!r}"
        )
    config = PreprocessConfig.from_dict(attrs.get("config") or {})
    gt_cfg = config.ground_truth
    if flow_mode is not None:
        gt_cfg = GroundTruthConfig.from_dict({**gt_cfg.to_dict(), "flow_mode": flow_mode})
    reader = _reader(str(Path(dataroot).expanduser().resolve()), version)
    plans = [ScenePlan.from_dict(s) for s in attrs.get("scenes") or []]
    flags = window_flags(store)
    n_windows = int(flags.size)
    staging = begin_staging(store, n_windows)
    done = 0
    total = int(flags.sum())
    for p in plans:
        committed = scene_is_committed(store, p)
        if not committed and not flags[p.window_start : p.window_stop].any():
            continue
        tokens = reader.sample_tokens(p.name)
        if len(tokens) != p.keyframes:
            raise PreprocessError(
                f"scene {p.name} has {len(tokens)} keyframes in {dataroot}, the store {p.keyframes}"
            )
        scene = reader.scene(p.name, lidar_rate="keyframes")
        if committed:
            stage_scene(store, p.name, _scene_ground_truth(store, scene, gt_cfg))
        for w in range(p.num_windows):
            index = p.window_start + w
            if not flags[index]:
                continue
            gt = window_ground_truth(scene.keyframes[w : w + 7], OUTPUT_GRID, gt_cfg)
            write_staged(
                staging,
                index,
                {
                    "vehicle": gt.vehicle,
                    "flow": gt.flow,
                    "flow_valid": gt.flow_valid,
                    "instance": gt.instance,
                    "instance_dynamic": gt.instance_dynamic,
                    "instance_token": gt.instance_tokens,
                },
            )
            done += 1
            if on_window:
                on_window(done, total)
    commit_staging(store)
    # only the ground-truth section changes; the other sections stay as the store recorded
    # them (a round trip through the config classes would fill in the defaults of fields
    # added since, e.g. a filter setting the stored DOGMs were not made with)
    stored = dict(attrs.get("config") or {})
    stored["ground_truth"] = gt_cfg.to_dict()
    update_root_attributes(store, {"config": stored})
    return RegenSummary(
        store=str(store),
        windows=done,
        scenes=len(plans),
        flow_mode=gt_cfg.flow_mode,
        seconds=time.perf_counter() - t0,
    )
