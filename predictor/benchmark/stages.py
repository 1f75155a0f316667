"""The stages of ``dogm benchmark``, each resumable: a run that stopped (killed, failed)
continues where it stopped, and a finished stage is not redone.

1. world: a synthetic nuScenes-format world with cameras (``synthetic_truth/config.json``,
   written last, marks it complete and records its config).
2. camera: the camera model trained on the train scenes (only for ``lss`` stores).
3. stores: one store per semantics source, preprocessed from the same world (resumed scene
   by scene by :func:`dogm_pipeline.preprocess.preprocess`; on a Dask cluster when given).
4. runs: every row trained with every seed on each store, evaluated on the val split after
   each point of the step schedule (a learning curve; each point is a JSON file written
   atomically, the mark that it is done); copy-present once per store.
5. report: :mod:`predictor.benchmark.summary` reads every point and writes the tables.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from predictor.ablation import AblationConfig, run_ablation
from predictor.baselines.copy_present import COPY_PRESENT
from predictor.benchmark.config import BenchmarkConfig, BenchmarkLayout, read_manifest
from predictor.engine.checkpoint import atomic_write_text, checkpoint_path
from predictor.errors import ConfigError
from predictor.evaluate import EvalConfig, evaluate_on_store
from predictor.train import TrainConfig

if TYPE_CHECKING:
    from dogm_pipeline.preprocess.cluster import ClusterConfig
    from dogm_pipeline.synthetic import SynthConfig

#: on_event(stage, message): progress lines for the caller to print.
EventHook = Callable[[str, str], None]


class BenchmarkError(ConfigError):
    """A stage cannot run or failed; the message says which and what to do."""


def _ignore(stage: str, message: str) -> None:
    del stage, message


def synth_config(config: BenchmarkConfig) -> SynthConfig:
    """The world of a benchmark: ``dogm synth`` with its defaults and cameras."""
    from dogm_pipeline.synthetic import SynthConfig

    return SynthConfig(
        num_scenes=config.scenes,
        val_scenes=config.val_scenes,
        duration_s=config.seconds,
        seed=config.world_seed,
        cameras=True,
    )


def open_benchmark(root: Path, config: BenchmarkConfig) -> BenchmarkLayout:
    """Create the folder or check that the run already in it made the same data.

    Raises:
        BenchmarkError: OUT holds a benchmark of other data options (listed).
    """
    layout = BenchmarkLayout(Path(root).expanduser().resolve())
    if layout.root.exists() and not layout.root.is_dir():
        raise BenchmarkError(f"{layout.root} exists and is not a folder: choose another OUT")
    earlier = read_manifest(layout)
    stages: dict[str, Any] = {}
    if earlier is not None:
        old = BenchmarkConfig.from_dict(earlier["config"])
        changed = config.data_mismatch(old)
        if changed:
            raise BenchmarkError(
                f"{layout.root} holds a benchmark made with other data options "
                f"({'; '.join(changed)}): pass the earlier values to resume it, or choose "
                "another OUT"
            )
        stages = dict(earlier.get("stages", {}))
    layout.root.mkdir(parents=True, exist_ok=True)
    _write_manifest(layout, config, stages)
    return layout


def _write_manifest(
    layout: BenchmarkLayout, config: BenchmarkConfig, stages: dict[str, Any]
) -> None:
    text = json.dumps({"config": config.to_dict(), "stages": stages}, indent=2) + "\n"
    atomic_write_text(text, layout.manifest)


def record_stage(
    layout: BenchmarkLayout, config: BenchmarkConfig, name: str, info: dict[str, Any]
) -> None:
    """Add what a stage did (its wall time, numbers) to the manifest."""
    earlier = read_manifest(layout) or {}
    stages = dict(earlier.get("stages", {}))
    stages[name] = info
    _write_manifest(layout, config, stages)


def build_world(
    layout: BenchmarkLayout, config: BenchmarkConfig, on_event: EventHook = _ignore
) -> float:
    """Stage 1; returns the seconds it took (0 when the world was complete already).

    Raises:
        BenchmarkError: the folder holds a world of another config.
    """
    from dogm_pipeline.synthetic import TRUTH_DIR, SynthConfig, write_world
    from dogm_pipeline.synthetic.writer import GENERATOR_VERSION

    cfg = synth_config(config)
    expected = json.loads(
        json.dumps({"generator_version": GENERATOR_VERSION, "config": cfg.to_dict()})
    )
    marker = layout.world / TRUTH_DIR / "config.json"
    if marker.is_file():
        found = json.loads(marker.read_text())
        if isinstance(found, dict) and isinstance(found.get("config"), dict):
            # an option added to SynthConfig after the world was written takes its default,
            # which by the generator's rule writes what the world was written with
            defaults = json.loads(json.dumps(SynthConfig().to_dict()))
            found["config"] = {**defaults, **found["config"]}
        if found == expected:
            on_event("world", f"{layout.world} complete ({config.scenes} scenes)")
            return 0.0
        raise BenchmarkError(
            f"{layout.world} holds a synthetic world of another config ({marker}); delete the "
            "folder or choose another OUT"
        )
    on_event("world", f"writing {config.scenes} scenes of {config.seconds:g} s to {layout.world}")
    t0 = time.perf_counter()
    write_world(layout.world, cfg)
    return time.perf_counter() - t0


def train_camera_model(
    layout: BenchmarkLayout, config: BenchmarkConfig, on_event: EventHook = _ignore
) -> dict[str, Any]:
    """Stage 2: the camera model on the train scenes; its validation report on the val ones."""
    from dogm_pipeline.semantics.camera import camera_preset, train_on_dataroot, validation_report
    from dogm_pipeline.synthetic import VERSION

    run = camera_preset(config.camera_preset)
    resume = checkpoint_path(layout.camera).exists()
    report = validation_report(layout.camera) if resume else None
    if report is not None and int(report.get("steps", -1)) == config.camera_steps:
        on_event("camera", f"{layout.camera} trained ({config.camera_steps} steps)")
        return report
    on_event("camera", f"training {run.preset} for {config.camera_steps} steps -> {layout.camera}")
    every = max(1, config.camera_steps // 10)
    t0 = time.perf_counter()

    def on_step(step: int, total: int, terms: Any) -> None:
        if step % every == 0 or step == total:
            on_event("camera", f"step {step}/{total} bce {terms.scalars()['bce']:.4f}")

    _, report = train_on_dataroot(
        layout.world,
        VERSION,
        run,
        layout.camera,
        TrainConfig(
            steps=config.camera_steps,
            seed=config.world_seed,
            checkpoint_every=max(1, config.camera_steps // 4),
            device=config.device,
            tensorboard=False,
            image_every=0,
            resume=resume,
        ),
        split="train",
        val_split="val",
        on_step=on_step,
    )
    if report is None:
        raise BenchmarkError(f"the camera run {layout.camera} wrote no validation report")
    report = {**report, "train_seconds": time.perf_counter() - t0}
    return report


def build_store(
    layout: BenchmarkLayout,
    config: BenchmarkConfig,
    semantics: str,
    cluster: ClusterConfig | None = None,
    on_event: EventHook = _ignore,
) -> dict[str, Any]:
    """Stage 3 for one semantics source; the preprocessing summary."""
    from dogm_pipeline.preprocess import PreprocessConfig, ProgressHooks, preprocess
    from dogm_pipeline.synthetic import VERSION

    record = None
    if semantics == "lss":
        from dogm_pipeline.semantics.camera import model_record

        record = model_record(layout.camera)
    base = {
        k: v
        for k, v in (config.preprocess or {}).items()
        if k not in ("semantics", "semantics_model")
    }
    pconfig = PreprocessConfig.from_dict({**base, "semantics": semantics, "semantics_model": None})
    if record is not None:
        pconfig = dataclasses.replace(pconfig, semantics_model=record)
    store = layout.store(semantics)
    store.parent.mkdir(parents=True, exist_ok=True)
    on_event("stores", f"preprocessing {store} (semantics {semantics})")

    def on_done(result: Any) -> None:
        on_event("stores", f"{semantics}: {result.name} {result.status} ({result.seconds:.1f} s)")

    device = "cpu" if config.device == "auto" else config.device
    summary = preprocess(
        layout.world,
        VERSION,
        store,
        pconfig,
        cluster=cluster,
        hooks=ProgressHooks(on_scene_done=on_done),
        semantics_device=device,
    )
    if summary.failed:
        names = ", ".join(r.name for r in summary.failed)
        raise BenchmarkError(
            f"preprocessing {store} failed for scene(s) {names}; see the messages above, fix "
            "and rerun the same command (finished scenes are kept)"
        )
    return summary.to_dict()


def run_point(
    layout: BenchmarkLayout,
    config: BenchmarkConfig,
    semantics: str,
    seed: int,
    steps: int,
    on_event: EventHook = _ignore,
) -> dict[str, Any]:
    """Stage 4 for one (store, seed, step count): train every row to ``steps`` (resuming
    from the previous point) and evaluate it on the val split; the point's reports.

    A point written by an earlier call keeps its rows; the rows it lacks (a call that names
    more ``--rows``) are trained and evaluated and added to it, the others are not run again.
    """
    point = layout.curve_point(semantics, seed, steps)
    done: dict[str, Any] = {"runs": {}, "seconds": {}}
    if point.is_file():
        done = json.loads(point.read_text())
    missing = tuple(row for row in config.row_presets if row not in done["runs"])
    if not missing:
        return done
    last = steps == config.steps[-1]
    ablation = AblationConfig(
        size=config.size,
        train=TrainConfig(
            steps=steps,
            seed=seed,
            device=config.device,
            tensorboard=False,
            image_every=0,
            checkpoint_every=steps,
        ),
        eval=EvalConfig(device=config.device, max_windows=config.max_windows),
        batch_size=config.batch_size,
        baselines=False,
        report=last,
        rows=missing,
    )
    seconds: dict[str, float] = {}
    current: list[tuple[str, float]] = []  # (stage key, start) of the stage running

    def lap() -> None:
        if current:
            key, start = current.pop()
            seconds[key] = time.perf_counter() - start

    def on_run(name: str, stage: str) -> None:
        lap()
        current.append((f"{name} {stage}", time.perf_counter()))
        on_event("runs", f"{semantics} seed {seed} steps {steps}: {name} {stage}")

    result = run_ablation(
        layout.store(semantics), layout.runs(semantics, seed), ablation, on_run=on_run
    )
    lap()
    data = {
        "steps": steps,
        "seed": seed,
        "semantics": semantics,
        "seconds": {**done["seconds"], **seconds},
        "runs": {**done["runs"], **result["runs"]},
    }
    point.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", point)
    return data


def evaluate_copy_present(
    layout: BenchmarkLayout, config: BenchmarkConfig, semantics: str, on_event: EventHook = _ignore
) -> dict[str, Any]:
    """Copy-present on the val split of one store (once: it trains nothing)."""
    path = layout.copy_present(semantics)
    if path.is_file():
        data: dict[str, Any] = json.loads(path.read_text())
        return data
    on_event("runs", f"{semantics}: evaluating {COPY_PRESENT}")
    eval_config = EvalConfig(device=config.device, max_windows=config.max_windows)
    report = evaluate_on_store(COPY_PRESENT, layout.store(semantics), eval_config, split="val")
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(json.dumps(report, indent=2, allow_nan=False) + "\n", path)
    return report


def run_benchmark(
    root: Path,
    config: BenchmarkConfig,
    *,
    cluster: ClusterConfig | None = None,
    stop_after: str | None = None,
    on_event: EventHook = _ignore,
) -> BenchmarkLayout:
    """Every stage in order, resuming; ``stop_after`` one of world, camera, stores, runs.

    Returns the layout; the report is written by :func:`predictor.benchmark.write_report`.
    """
    stages = ("world", "camera", "stores", "runs")
    if stop_after is not None and stop_after not in stages:
        raise BenchmarkError(f"--stop-after must be one of {', '.join(stages)}, got {stop_after!r}")
    layout = open_benchmark(root, config)
    seconds = build_world(layout, config, on_event)
    if seconds:
        record_stage(layout, config, "world", {"seconds": seconds})
    if stop_after == "world":
        return layout
    if "lss" in config.semantics:
        report = train_camera_model(layout, config, on_event)
        if "train_seconds" in report:  # trained by this call
            record_stage(layout, config, "camera", _camera_summary(report))
    if stop_after == "camera":
        return layout
    for semantics in config.semantics:
        t0 = time.perf_counter()
        summary = build_store(layout, config, semantics, cluster, on_event)
        if summary["written"]:
            record_stage(
                layout,
                config,
                f"store-{semantics}",
                {"seconds": time.perf_counter() - t0, "summary": summary},
            )
    if stop_after == "stores":
        return layout
    for semantics in config.semantics:
        evaluate_copy_present(layout, config, semantics, on_event)
        for seed in config.seed_list:
            for steps in config.steps:
                run_point(layout, config, semantics, seed, steps, on_event)
    return layout


def _camera_summary(report: dict[str, Any]) -> dict[str, Any]:
    keep = ("iou", "keyframes", "split", "steps", "train_seconds")
    return {k: report[k] for k in keep if k in report}


__all__ = [
    "BenchmarkError",
    "build_store",
    "build_world",
    "evaluate_copy_present",
    "open_benchmark",
    "run_benchmark",
    "run_point",
    "synth_config",
    "train_camera_model",
]
