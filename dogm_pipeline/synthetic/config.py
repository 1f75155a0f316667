"""Configuration of the synthetic nuScenes-format world generator."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from dogm_pipeline.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class SynthConfig:
    """What :func:`dogm_pipeline.synthetic.write_world` generates.

    An option added later defaults to what the generator wrote before it existed (the same
    files), so a world's recorded config without it reads as that default (the benchmark's
    world stage relies on this).

    Attributes:
        num_scenes: number of scenes, each with its own ego route and agents, in one world.
        val_scenes: how many of them (the last) are held out for validation: they are named
            ``synth-val-NNNN``, which ``sensors/splits.py`` puts into the ``val`` split; the
            others, ``synth-NNNN``, get the hashed split of any unofficial scene name.
        duration_s: length of every scene in seconds; rounded to whole 0.5 s keyframe steps
            (a scene of ``duration_s`` has ``round(duration_s / 0.5) + 1`` keyframes).
        seed: seed of every random choice; same seed and config give identical files.
        camera_scale: image size factor of the 6 cameras (1.0 gives 1600 x 900 pixels).
        cameras: write the 6 camera streams (JPEGs); off gives LiDAR-only dataroots.
        num_moving_vehicles: vehicles that drive (cars, trucks, buses, police, motorcycles).
        num_parked_vehicles: vehicles and trailers that never move.
        num_pedestrians: pedestrians on the sidewalks (some standing).
        num_cyclists: bicycles with riders on the road edge.
        lidar_range_noise_m: standard deviation of the Gaussian LiDAR range noise.
        lidar_dropout: probability that a return is lost.
        lidar_dropout_run_beams: mean length, in firing steps, of a run of lost returns
            along a beam (1: each return lost on its own).
        lidar_reflection_fraction: fraction of returns that come back by a detour
            (multipath off wet road, glass, car bodies): their range grows by
            U(1, ``lidar_reflection_max_m``) m, so ground returns land below the ground.
        lidar_reflection_max_m: the longest detour, metres.
        lidar_reflection_max_cos: only returns whose incidence cosine (ray against the
            surface normal) is below this come back by a detour: a specular detour needs a
            grazing ray (1: any return; the realistic 0.15 takes flat road from ~12 m
            out, which puts the below-ground returns where scene-0916's lie, 24-56 m).
        vegetation_spacing_m: mean distance between hedges or trees along every sidewalk
            side (0: none); porous for the LiDAR (``vegetation_extinction_per_m``).
        vegetation_extinction_per_m: a ray that enters vegetation stops after an
            exponential depth of this rate (1/m), or passes through.
        clutter_spacing_m: mean distance between bollards, bins and bicycle racks along every
            sidewalk side (0: none).
        jpeg_quality: OpenCV JPEG quality of the camera images (1..100).
        start_timestamp_us: timestamp of the first keyframe of the first scene.
        instance_masks: also write, for every keyframe camera image, a uint16 PNG instance
            mask ``synthetic_truth/<scene>_masks/<sample_data_token>.png`` (0 sky, 1 ground,
            2 + m object m of the truth file, 2 + M + s static box s).
    """

    num_scenes: int = 1
    val_scenes: int = 0
    duration_s: float = 20.0
    seed: int = 0
    camera_scale: float = 0.25
    cameras: bool = True
    num_moving_vehicles: int = 14
    num_parked_vehicles: int = 14
    num_pedestrians: int = 12
    num_cyclists: int = 2
    lidar_range_noise_m: float = 0.02
    lidar_dropout: float = 0.01
    lidar_dropout_run_beams: float = 1.0
    lidar_reflection_fraction: float = 0.0
    lidar_reflection_max_m: float = 12.0
    lidar_reflection_max_cos: float = 1.0
    vegetation_spacing_m: float = 0.0
    vegetation_extinction_per_m: float = 1.5
    clutter_spacing_m: float = 0.0
    jpeg_quality: int = 90
    start_timestamp_us: int = 1_532_402_927_647_951
    instance_masks: bool = False

    def __post_init__(self) -> None:
        _require(
            isinstance(self.num_scenes, int) and 1 <= self.num_scenes <= 100,
            "num_scenes",
            self.num_scenes,
            "an integer in 1..100",
        )
        _require(
            isinstance(self.val_scenes, int) and 0 <= self.val_scenes <= self.num_scenes,
            "val_scenes",
            self.val_scenes,
            f"an integer in 0..num_scenes ({self.num_scenes})",
        )
        _require(
            isinstance(self.duration_s, int | float)
            and math.isfinite(self.duration_s)
            and 1.0 <= self.duration_s <= 600.0,
            "duration_s",
            self.duration_s,
            "a number of seconds in 1..600",
        )
        _require(
            isinstance(self.seed, int) and 0 <= self.seed < 2**31,
            "seed",
            self.seed,
            "an integer in 0..2**31-1",
        )
        _require(
            isinstance(self.camera_scale, int | float)
            and math.isfinite(self.camera_scale)
            and 0.02 <= self.camera_scale <= 1.0,
            "camera_scale",
            self.camera_scale,
            "a factor in 0.02..1.0 (1.0 gives 1600 x 900 images)",
        )
        for name in (
            "num_moving_vehicles",
            "num_parked_vehicles",
            "num_pedestrians",
            "num_cyclists",
        ):
            value = getattr(self, name)
            _require(
                isinstance(value, int) and 0 <= value <= 200, name, value, "an integer in 0..200"
            )
        _require(
            isinstance(self.lidar_range_noise_m, int | float)
            and 0.0 <= self.lidar_range_noise_m <= 0.5,
            "lidar_range_noise_m",
            self.lidar_range_noise_m,
            "a standard deviation in 0..0.5 m",
        )
        _require(
            isinstance(self.lidar_dropout, int | float) and 0.0 <= self.lidar_dropout < 0.5,
            "lidar_dropout",
            self.lidar_dropout,
            "a probability in [0, 0.5)",
        )
        for name, lo, hi, what in (
            ("lidar_dropout_run_beams", 1.0, 1000.0, "a mean run length in 1..1000 steps"),
            ("lidar_reflection_fraction", 0.0, 0.5, "a fraction in 0..0.5"),
            ("lidar_reflection_max_m", 1.0, 100.0, "a detour in 1..100 m"),
            ("lidar_reflection_max_cos", 0.0, 1.0, "an incidence cosine in 0..1"),
            ("vegetation_extinction_per_m", 0.01, 100.0, "a rate in 0.01..100 per metre"),
        ):
            value = getattr(self, name)
            _require(
                isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi,
                name,
                value,
                what,
            )
        for name in ("vegetation_spacing_m", "clutter_spacing_m"):
            value = getattr(self, name)
            _require(
                isinstance(value, int | float)
                and math.isfinite(value)
                and (value == 0.0 or 2.0 <= value <= 1000.0),
                name,
                value,
                "0 (none) or a spacing in 2..1000 m",
            )
        _require(
            isinstance(self.jpeg_quality, int) and 1 <= self.jpeg_quality <= 100,
            "jpeg_quality",
            self.jpeg_quality,
            "an integer in 1..100",
        )
        _require(
            isinstance(self.start_timestamp_us, int) and self.start_timestamp_us > 0,
            "start_timestamp_us",
            self.start_timestamp_us,
            "a positive integer of microseconds",
        )

    @property
    def num_keyframes(self) -> int:
        """Keyframes (2 Hz samples) per scene."""
        return int(round(self.duration_s / 0.5)) + 1

    def scene_name(self, index: int) -> str:
        """Name of scene ``index`` (0-based): ``synth-NNNN``, or ``synth-val-NNNN`` for the
        last ``val_scenes``. "synth-" rather than nuScenes' "scene-": a real scene name would
        be given its official split (sensors/splits.py), which a synthetic scene must not get."""
        held_out = index >= self.num_scenes - self.val_scenes
        return f"synth-{'val-' if held_out else ''}{index + 1:04d}"

    @property
    def num_sweeps(self) -> int:
        """LiDAR sweeps (20 Hz) per scene; the first and last sweeps are keyframes."""
        return (self.num_keyframes - 1) * 10 + 1

    @property
    def image_size_px(self) -> tuple[int, int]:
        """(width, height) of every camera image."""
        return (int(round(1600 * self.camera_scale)), int(round(900 * self.camera_scale)))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of every field (JSON-serialisable)."""
        return asdict(self)

    @property
    def realistic_lidar(self) -> bool:
        """Any of the real-LiDAR effects of :data:`REALISTIC_LIDAR` is on."""
        return any(getattr(self, k) != getattr(SynthConfig, k) for k in REALISTIC_LIDAR)

    @staticmethod
    def realistic(**overrides: Any) -> SynthConfig:
        """The defaults with the real-LiDAR effects of :data:`REALISTIC_LIDAR` on (their
        values measured on real nuScenes with ``dogm lidar-stats``, docs/synthetic.md),
        updated with ``overrides``."""
        return SynthConfig(**{**REALISTIC_LIDAR, **overrides})


#: The real-LiDAR effects at the values measured on scene-0916 with ``dogm lidar-stats``
#: (docs/synthetic.md): missing beams of the ground-facing rings and their run length,
#: returns below the ground, and the vegetation and clutter that bring the synthetic
#: obstacle depth jumps and scan-to-scan consistency toward the real ones.
REALISTIC_LIDAR: dict[str, Any] = {
    "lidar_dropout": 0.05,
    "lidar_dropout_run_beams": 3.5,
    "lidar_reflection_fraction": 0.15,
    "lidar_reflection_max_m": 30.0,
    "lidar_reflection_max_cos": 0.15,
    "vegetation_spacing_m": 12.0,
    "clutter_spacing_m": 15.0,
}


def _require(ok: bool, name: str, value: object, what: str) -> None:
    if not ok:
        raise ConfigError(f"SynthConfig.{name} must be {what}, got {value!r}")
