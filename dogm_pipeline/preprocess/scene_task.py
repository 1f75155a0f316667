"""One scene of a preprocessing run as an independent, picklable task.

The window layout follows from the tables before any filtering (scene -> window index range),
so every scene writes disjoint chunks: :func:`process_scene` is a pure top-level function of a
:class:`SceneTask`, run in process or on Dask workers (:mod:`.execution`). It never touches
the root of the store and never resizes an array (the client made them), and running it twice
gives the same store: a rerun rewrites the same chunks, or finds its scene finished by an
earlier attempt and commits nothing.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from data_schemas import v1
from dogm_pipeline.errors import DogmFlowError, PreprocessError
from dogm_pipeline.filter import DogmFrame, iter_scene
from dogm_pipeline.ground_truth import frame_ground_truth
from dogm_pipeline.preprocess.assembly import (
    build_window,
    keyframe_scene_arrays,
    scene_instance_ids,
    scene_whole_arrays,
)
from dogm_pipeline.preprocess.clock import stage, timed
from dogm_pipeline.preprocess.config import PreprocessConfig
from dogm_pipeline.semantics import SemanticsContext, make_semantics_source
from dogm_pipeline.sensors import NuScenesReader, load_lidar_points
from dogm_pipeline.sensors.records import SceneRecord
from dogm_pipeline.storage import (
    SceneWriter,
    WindowWriter,
    begin_scene,
    open_windows,
    os_error_text,
    scene_is_finished,
)


@dataclass(frozen=True, kw_only=True)
class SceneTask:
    """One scene to preprocess: picklable, everything a worker needs."""

    dataroot: str
    version: str
    store: str
    plan: v1.SceneEntry
    config: PreprocessConfig
    #: where a learned semantics source runs (cpu, cuda[:i]) and its keyframes per batch
    semantics_device: str = "cpu"
    semantics_batch_size: int = 4
    #: an object with put() for progress events (picklable: it travels to the worker), or None
    progress: Any = None


@dataclass(frozen=True, kw_only=True)
class SceneResult:
    """What happened to one scene (``worker`` and ``worker_deaths`` filled in by the run)."""

    name: str
    status: Literal["written", "skipped", "failed"]
    windows: int = 0
    sweeps: int = 0
    seconds: float = 0.0
    scene_seconds: float = 0.0
    reason: str = ""
    detail: str = ""
    #: the worker that ran it (its address, or "this process")
    worker: str = ""
    #: times a worker died while running it (the scene was rerun each time)
    worker_deaths: int = 0


_READERS: dict[tuple[str, str], NuScenesReader] = {}


def cached_reader(dataroot: str, version: str) -> NuScenesReader:
    """One reader per process and dataroot (the devkit loads the tables once)."""
    key = (dataroot, version)
    if key not in _READERS:
        _READERS[key] = NuScenesReader(dataroot, version)
    return _READERS[key]


def _emit(task: SceneTask, *event: Any) -> None:
    if task.progress is not None:
        task.progress.put(event)


def too_short_reason(keyframes: int) -> str:
    """The summary's note for a scene with fewer keyframes than one window, else ''."""
    if v1.window_count(keyframes):
        return ""
    return (
        f"too short for one window: {keyframes} keyframes, a window needs {v1.WINDOW_FRAMES}; "
        "its DOGMs are stored, it adds no training windows"
    )


def failure_reason(exc: Exception, store: str) -> str:
    """One line saying why a scene failed: the error's own message, or for an OS error on
    the store what happened to which file."""
    if isinstance(exc, DogmFlowError):
        return str(exc)
    if isinstance(exc, OSError):
        in_store = exc.filename is None or str(exc.filename).startswith(str(store))
        if in_store:
            return (
                f"writing the store {store} failed: {os_error_text(exc)}; free space or fix "
                "the folder's permissions, then rerun to resume"
            )
        return f"reading failed: {os_error_text(exc)}"
    return f"{type(exc).__name__}: {exc}"


def process_scene(task: SceneTask) -> SceneResult:
    """Filter one scene, make its windows and commit it to the store (see storage)."""
    with stage("other"):  # its time outside the named stages (clock.py)
        return _process_scene(task)


def _through_last_keyframe(scene: SceneRecord) -> SceneRecord:
    """The scene without the LiDAR records after its last keyframe: they make no output."""
    last = max((i for i, s in enumerate(scene.lidar) if s.is_key_frame), default=None)
    if last is None or last == len(scene.lidar) - 1:
        return scene
    return dataclasses.replace(scene, lidar=scene.lidar[: last + 1])


def _stream_scene(task: SceneTask, scene: SceneRecord, store: Path) -> None:
    """Filter the scene and write it keyframe by keyframe: each keyframe's grids and ground
    truth go to the staged scene group as the filter makes them, and a window as soon as its
    input keyframes t-2..t exist, so a scene holds three keyframes' DOGMs at a time, not
    all of them (docs/throughput.md). Nothing is committed before the last keyframe."""
    config, plan, name = task.config, task.plan, task.plan.name
    semantics = make_semantics_source(
        config.semantics,
        SemanticsContext(
            dataroot=Path(task.dataroot),
            version=task.version,
            ground_truth=config.ground_truth,
            model=config.semantics_model,
            device=task.semantics_device,
            batch_size=task.semantics_batch_size,
        ),
    )
    with stage("ground_truth"):
        tokens, ids = scene_instance_ids(scene, config.ground_truth)
    with stage("write"):
        begin_scene(store, plan)
        windows = WindowWriter(open_windows(store))
        staged = SceneWriter(store, plan)
    try:
        frames = iter_scene(
            scene,
            config.filter,
            load_points=timed("read", load_lidar_points),
            on_sweep=lambda i, n: _emit(task, "sweep", name, i + 1, n),
        )
        recent: dict[int, DogmFrame] = {}
        grid_poses = []
        for k in range(plan.keyframes):
            with stage("filter_cycle"):
                frame = next(frames, None)
            if frame is None:
                raise PreprocessError(
                    f"scene {name}: the filter made {k} keyframe frames, the scene has "
                    f"{plan.keyframes}; its LiDAR keyframes do not match its samples"
                )
            recent[k] = frame
            grid_poses.append(frame.grid_pose)
            with stage("ground_truth"):
                truth = frame_ground_truth(
                    scene.keyframes[k], frame.grid, frame.grid_pose, ids, config.ground_truth
                )
            with stage("write"):
                staged.add_keyframe(keyframe_scene_arrays(frame, truth))
            w = k - v1.PRESENT_INDEX  # the window whose present keyframe is k
            if 0 <= w < plan.num_windows:
                window = build_window(scene, recent, w, config, semantics)
                with stage("write"):
                    windows.write(plan.window_start + w, window)
                _emit(task, "window", name, w + 1, plan.num_windows)
            recent.pop(k - v1.PRESENT_INDEX, None)  # no later window reads it
        whole, attributes = scene_whole_arrays(scene, grid_poses, tokens, config.filter.grid)
        with stage("write"):
            for array, value in whole.items():
                staged.write(array, value)
            staged.commit(attributes)
    except BaseException:
        staged.abort()
        raise


def _process_scene(task: SceneTask) -> SceneResult:
    t0 = time.perf_counter()
    name = task.plan.name
    config = task.config
    store = Path(task.store)
    try:
        if scene_is_finished(store, task.plan):
            # an earlier attempt committed it and its worker died before the result reached
            # the client: the scene is in the store once
            return SceneResult(
                name=name,
                status="written",
                windows=task.plan.num_windows,
                seconds=time.perf_counter() - t0,
                reason="committed by an earlier attempt of this task",
            )
        with stage("read"):
            reader = cached_reader(task.dataroot, task.version)
            scene = reader.scene(name, lidar_rate=config.lidar_rate)
        if len(scene.keyframes) != task.plan.keyframes:
            raise PreprocessError(
                f"scene {name} has {len(scene.keyframes)} keyframes, the store planned "
                f"{task.plan.keyframes}; the tables changed since the store was made: pass --overwrite"
            )
        scene = _through_last_keyframe(scene)
        _emit(task, "start", name, len(scene.lidar))
        _stream_scene(task, scene, store)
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
            reason=too_short_reason(task.plan.keyframes),
        )
    except Exception as exc:  # reported per scene; --keep-going decides whether to go on
        reason = failure_reason(exc, task.store)
        return SceneResult(
            name=name,
            status="failed",
            seconds=time.perf_counter() - t0,
            reason=reason,
            detail=traceback.format_exc(),
        )
