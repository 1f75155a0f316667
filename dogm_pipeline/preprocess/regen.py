"""``dogm regen-flow``: recompute the ground truth of a store from the annotations (no filter)
and swap the new arrays in atomically (the staging protocol of :mod:`dogm_pipeline.storage.regen`)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from data_schemas import v1
from dogm_pipeline.errors import PreprocessError, StoreError
from dogm_pipeline.ground_truth import GroundTruthConfig
from dogm_pipeline.preprocess.assembly import scene_truth_arrays, window_truth, window_truth_arrays
from dogm_pipeline.preprocess.config import PreprocessConfig
from dogm_pipeline.preprocess.scene_task import cached_reader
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
    commit_staging,
    finish_interrupted_swap,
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
    """Recompute the ground truth of every complete window and committed scene.

    Raises:
        StoreError: not a store of this schema version.
        PreprocessError: the dataroot's tables no longer match the store's windows.
    """
    t0 = time.perf_counter()
    store = Path(store)
    read_root_attributes(store)  # a store of this schema version, before touching it
    finish_interrupted_swap(store)  # an interrupted run's swap first, then the check
    check_store_readable(store)
    attrs = read_root_attributes(store)
    gt_cfg = PreprocessConfig.from_dict(attrs.config).ground_truth
    if flow_mode is not None:
        gt_cfg = GroundTruthConfig.from_dict({**gt_cfg.to_dict(), "flow_mode": flow_mode})
    reader = cached_reader(str(Path(dataroot).expanduser().resolve()), version)
    flags = window_flags(store)
    staging = begin_staging(store, int(flags.size))
    done, total = 0, int(flags.sum())
    checksums: dict[str, dict[str, dict[str, list[int]]]] = {}
    for p in attrs.scenes:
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
            stage_scene(
                store, p.name, scene_truth_arrays(scene, read_scene_grids(store, p.name), gt_cfg)
            )
        for w in range(p.num_windows):
            index = p.window_start + w
            if not flags[index]:
                continue
            write_staged(staging, index, window_truth_arrays(window_truth(scene, w, gt_cfg)))
            done += 1
            if on_window:
                on_window(done, total)
        if committed and _has_checksums(store, p.name):
            checksums[p.name] = staged_checksums(store, p)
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
    )


def _has_checksums(store: Path, scene: str) -> bool:
    meta = store / v1.SCENES_GROUP / scene / "zarr.json"
    return v1.CHECKSUM_ATTRIBUTE in (json.loads(meta.read_text()).get("attributes") or {})
