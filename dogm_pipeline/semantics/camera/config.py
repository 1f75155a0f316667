"""Frozen configurations of the camera semantics network (Lift-Splat-Shoot, Philion & Fidler
2020): the lift (image encoder, depth bins), the BEV grid and encoder, the augmentation, the
optimiser, and the run that ties them to the ground truth it learns."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, Literal

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.geometry import GridSpec
from dogm_pipeline.ground_truth import GroundTruthConfig

Trunk = Literal["efficientnet-b0", "tiny"]
BevEncoderKind = Literal["resnet18", "tiny"]
SplatMethod = Literal["cumsum", "index_add"]
LrSchedule = Literal["constant", "cosine"]
TRUNKS: tuple[str, ...] = ("efficientnet-b0", "tiny")
BEV_ENCODERS: tuple[str, ...] = ("resnet18", "tiny")
SPLAT_METHODS: tuple[str, ...] = ("cumsum", "index_add")
LR_SCHEDULES: tuple[str, ...] = ("constant", "cosine")

#: How far a camera sits from the ego origin at most (nuScenes' rig: < 1.8 m); the BEV must
#: reach this beyond the farthest depth bin so that every frustum point lands in it.
CAMERA_REACH_M = 2.0


@dataclass(frozen=True, kw_only=True)
class LiftConfig:
    """The image encoder and the depth distribution of every feature pixel.

    Attributes:
        trunk: ``efficientnet-b0`` (LSS: EfficientNet-B0, stride-32 features upsampled and
            joined with stride 16) or ``tiny`` (a plain stride-``feature_stride`` CNN).
        image_height_px, image_width_px: network input (after resize and crop).
        feature_stride: input pixels per feature pixel (16 for the EfficientNet trunk).
        depth_min_m, depth_max_m, depth_step_m: depth bins [min, max) by step (LSS: 4-45 m by
            1 m, 41 bins); distances along the camera's optical axis.
        context_channels: C, features lifted per depth bin (LSS: 64).
        trunk_channels: widths of the tiny trunk's stride-2 stages (one per halving).
        ground_prior: give the depth head each feature pixel's ray geometry (an option
            beyond LSS): the depth at which the ray meets the ground plane of the flat ego
            frame, as input channels and as a gated prior on the depth logits peaked at that
            depth (see :class:`~dogm_pipeline.semantics.camera.image_encoder.ImageEncoder`).
    """

    trunk: Trunk = "efficientnet-b0"
    image_height_px: int = 128
    image_width_px: int = 352
    feature_stride: int = 16
    depth_min_m: float = 4.0
    depth_max_m: float = 45.0
    depth_step_m: float = 1.0
    context_channels: int = 64
    trunk_channels: tuple[int, ...] = ()
    ground_prior: bool = False

    def __post_init__(self) -> None:
        if self.trunk not in TRUNKS:
            raise ConfigError(f"lift.trunk must be one of {TRUNKS}, got {self.trunk!r}")
        if self.trunk == "efficientnet-b0" and self.feature_stride != 16:
            raise ConfigError("lift.feature_stride must be 16 with the efficientnet-b0 trunk")
        if self.trunk == "tiny" and 2 ** len(self.trunk_channels) != self.feature_stride:
            raise ConfigError(
                f"lift.trunk_channels must name log2(feature_stride) = "
                f"{math.log2(self.feature_stride):g} stages, got {self.trunk_channels}"
            )
        for name in ("image_height_px", "image_width_px"):
            value = getattr(self, name)
            if value < self.feature_stride or value % self.feature_stride:
                raise ConfigError(
                    f"lift.{name} must be a positive multiple of feature_stride "
                    f"{self.feature_stride}, got {value}"
                )
        if not 0 < self.depth_min_m < self.depth_max_m:
            raise ConfigError(
                f"lift depth bins need 0 < depth_min_m < depth_max_m, got "
                f"{self.depth_min_m}, {self.depth_max_m}"
            )
        if not self.depth_step_m > 0:
            raise ConfigError(f"lift.depth_step_m must be > 0, got {self.depth_step_m}")
        if self.context_channels < 1:
            raise ConfigError(f"lift.context_channels must be >= 1, got {self.context_channels}")

    @property
    def depth_bins(self) -> int:
        """D, the number of depth bins."""
        return int(round((self.depth_max_m - self.depth_min_m) / self.depth_step_m))

    @property
    def feature_shape(self) -> tuple[int, int]:
        """(fH, fW) of the feature grid."""
        return (
            self.image_height_px // self.feature_stride,
            self.image_width_px // self.feature_stride,
        )


@dataclass(frozen=True, kw_only=True)
class BevConfig:
    """The BEV grid the frustum is splatted onto, centred on the keyframe's flat ego pose,
    laid out like every grid of CONVENTIONS.md §2 (rows back, columns right).

    Attributes:
        cells: cells per side (LSS: 200).
        resolution_m: cell size (LSS: 0.5 m).
        z_min_m, z_max_m: height band of the single pillar bin, relative to the ego pose
            (LSS: -10..10 m).
        encoder: ``resnet18`` (LSS: ResNet-18 layers 1-3 with upsampling, from scratch) or
            ``tiny`` (two stride-2 stages and one skip).
        encoder_channels: widths of the tiny encoder's two stages.
    """

    cells: int = 200
    resolution_m: float = 0.5
    z_min_m: float = -10.0
    z_max_m: float = 10.0
    encoder: BevEncoderKind = "resnet18"
    encoder_channels: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.cells < 8 or self.cells % 4:
            raise ConfigError(f"bev.cells must be a multiple of 4 and >= 8, got {self.cells}")
        if not self.resolution_m > 0:
            raise ConfigError(f"bev.resolution_m must be > 0, got {self.resolution_m}")
        if not self.z_min_m < self.z_max_m:
            raise ConfigError(f"bev needs z_min_m < z_max_m, got {self.z_min_m}, {self.z_max_m}")
        if self.encoder not in BEV_ENCODERS:
            raise ConfigError(f"bev.encoder must be one of {BEV_ENCODERS}, got {self.encoder!r}")
        if self.encoder == "tiny" and len(self.encoder_channels) != 2:
            raise ConfigError(
                f"bev.encoder_channels must name 2 widths for the tiny encoder, got "
                f"{self.encoder_channels}"
            )

    @property
    def grid(self) -> GridSpec:
        return GridSpec(size_cells=self.cells, resolution_m=self.resolution_m)

    @property
    def length_m(self) -> float:
        return self.cells * self.resolution_m


@dataclass(frozen=True, kw_only=True)
class CameraModelConfig:
    """The network: lift, BEV and the splat between them.

    The BEV must reach every frustum point (half its side >= depth_max_m + CAMERA_REACH_M):
    then a keyframe's BEV holds all the cameras saw, and moved into the frame of any window
    it feeds (the 60 m crop of a later pose) it leaves no empty border where they saw.

    Attributes:
        splat: ``cumsum`` (the LSS cumsum trick with its own backward) or ``index_add``
            (``Tensor.index_add_``); same sums (``dogm bench lss`` times both).
    """

    lift: LiftConfig = field(default_factory=LiftConfig)
    bev: BevConfig = field(default_factory=BevConfig)
    splat: SplatMethod = "index_add"

    def __post_init__(self) -> None:
        if self.splat not in SPLAT_METHODS:
            raise ConfigError(f"splat must be one of {SPLAT_METHODS}, got {self.splat!r}")
        reach = self.lift.depth_max_m + CAMERA_REACH_M
        if 0.5 * self.bev.length_m < reach:
            raise ConfigError(
                f"the BEV ({self.bev.length_m:g} m) must reach every frustum point: half its "
                f"side must be >= depth_max_m + {CAMERA_REACH_M:g} = {reach:g} m; enlarge "
                "bev.cells or bev.resolution_m, or lower lift.depth_max_m"
            )


@dataclass(frozen=True, kw_only=True)
class AugmentConfig:
    """LSS's image augmentation (training only), relative to the evaluation resize
    ``base = max(H_in / H, W_in / W)`` so that any source image size works.

    Attributes:
        resize_range: resize factor over ``base``, drawn uniformly (LSS: 0.193..0.225 over
            0.22 for 1600 x 900, i.e. 0.877..1.023).
        bottom_crop_range: fraction of the resized height cut below the crop, drawn uniformly
            (LSS: 0..0.22; evaluation takes the mean).
        rotation_deg: rotation drawn in +-this (LSS: 5.4).
        flip: mirror the image left-right with probability 0.5.
        cameras_kept: cameras drawn per training sample (LSS: 5 of 6).
    """

    resize_range: tuple[float, float] = (0.877, 1.023)
    bottom_crop_range: tuple[float, float] = (0.0, 0.22)
    rotation_deg: float = 5.4
    flip: bool = True
    cameras_kept: int = 5

    def __post_init__(self) -> None:
        lo, hi = self.resize_range
        if not 0 < lo <= hi:
            raise ConfigError(f"augment.resize_range must be 0 < lo <= hi, got {self.resize_range}")
        lo, hi = self.bottom_crop_range
        if not 0 <= lo <= hi < 1:
            raise ConfigError(
                f"augment.bottom_crop_range must be 0 <= lo <= hi < 1, got {self.bottom_crop_range}"
            )
        if not 0 <= self.rotation_deg <= 45:
            raise ConfigError(f"augment.rotation_deg must be in [0, 45], got {self.rotation_deg}")
        if not 1 <= self.cameras_kept <= 6:
            raise ConfigError(f"augment.cameras_kept must be in 1..6, got {self.cameras_kept}")

    @property
    def eval_bottom_crop(self) -> float:
        return 0.5 * (self.bottom_crop_range[0] + self.bottom_crop_range[1])


@dataclass(frozen=True, kw_only=True)
class CameraOptimConfig:
    """LSS's optimisation: Adam 1e-3 at a constant rate, weight decay 1e-7, batch 4, gradient
    clip 5, BCE with pos_weight 2.13.

    Attributes:
        lr_schedule: ``constant`` (LSS) or ``cosine`` (linear warm-up over ``warmup_steps``,
            then a cosine decay to zero at the run's last step; see
            :mod:`~dogm_pipeline.semantics.camera.optim`).
        warmup_steps: steps of the linear warm-up of ``cosine``.
        depth_weight: weight of the cross entropy between the lift's depth softmax and the
            LiDAR depth bins of the feature pixels, added to the BCE (0: LSS, no depth
            supervision; see :mod:`~dogm_pipeline.semantics.camera.depth_target`).
        dice_weight: weight of a soft-Dice loss (1 - soft Dice of sigmoid(logits) against
            the targets over the batch) added to the BCE (0: LSS, BCE only). Dice pulls the
            operating point at logit 0 towards the IoU's optimum: `tiny` with weight 1
            scored 0.357 against 0.325 on the benchmark world (docs/semantics.md).
    """

    learning_rate: float = 1e-3
    weight_decay: float = 1e-7
    batch_size: int = 4
    grad_clip_norm: float | None = 5.0
    pos_weight: float = 2.13
    lr_schedule: LrSchedule = "constant"
    warmup_steps: int = 0
    depth_weight: float = 0.0
    dice_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.learning_rate <= 0:
            raise ConfigError(f"optim.learning_rate must be > 0, got {self.learning_rate}")
        if self.weight_decay < 0:
            raise ConfigError(f"optim.weight_decay must be >= 0, got {self.weight_decay}")
        if self.batch_size < 1:
            raise ConfigError(f"optim.batch_size must be >= 1, got {self.batch_size}")
        if self.grad_clip_norm is not None and self.grad_clip_norm <= 0:
            raise ConfigError(
                f"optim.grad_clip_norm must be > 0 or None, got {self.grad_clip_norm}"
            )
        if self.pos_weight <= 0:
            raise ConfigError(f"optim.pos_weight must be > 0, got {self.pos_weight}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ConfigError(
                f"optim.lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}"
            )
        if self.warmup_steps < 0:
            raise ConfigError(f"optim.warmup_steps must be >= 0, got {self.warmup_steps}")
        if not self.depth_weight >= 0:
            raise ConfigError(f"optim.depth_weight must be >= 0, got {self.depth_weight}")
        if not self.dice_weight >= 0:
            raise ConfigError(f"optim.dice_weight must be >= 0, got {self.dice_weight}")


#: The visibility conventions of the targets by their lowest visibility level.
VISIBILITY_CONVENTIONS: dict[int, str] = {
    1: "every vehicle box (LSS convention, no visibility filter)",
    2: "vehicle boxes at least 40 % visible (FIERY's filter: visibility level >= 2)",
    3: "vehicle boxes at least 60 % visible (visibility level >= 3)",
    4: "vehicle boxes at least 80 % visible (visibility level 4)",
}


def check_min_visibility(value: object) -> None:
    """Refuse a ``min_visibility`` that is no nuScenes visibility level (ConfigError)."""
    if value not in VISIBILITY_CONVENTIONS:
        raise ConfigError(
            f"min_visibility must be one of nuScenes' visibility levels 1-4, got "
            f"{value!r} (1: every box, LSS; 2: FIERY's filter)"
        )


@dataclass(frozen=True, kw_only=True)
class CameraRunConfig:
    """Everything that defines a trained camera model (written into its checkpoint).

    Attributes:
        preset: the preset it started from.
        model: the network.
        augment: training augmentation.
        optim: optimiser and loss weight.
        ground_truth: the vehicle classes and positive coverage of the targets.
        min_visibility: the lowest nuScenes visibility level (1-4) of a box drawn into the
            targets of training and evaluation. 1 (the default): every vehicle box counts,
            seen by a camera or not, the LSS convention; 2: boxes less than 40 % visible over
            the six cameras are left out (background), FIERY's filter, which scores 3-4 IoU
            points higher on nuScenes. A box whose record has no visibility always counts.
        backbone_weights: the local trunk weights file the run started from ('' for none).
    """

    preset: str
    model: CameraModelConfig = field(default_factory=CameraModelConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    optim: CameraOptimConfig = field(default_factory=CameraOptimConfig)
    ground_truth: GroundTruthConfig = field(default_factory=GroundTruthConfig)
    min_visibility: int = 1
    backbone_weights: str = ""

    def __post_init__(self) -> None:
        if not self.preset:
            raise ConfigError("preset must be a non-empty name")
        check_min_visibility(self.min_visibility)

    def visibility_convention(self) -> str:
        """The targets' visibility convention in words (reports, ``dogm lss evaluate``)."""
        return VISIBILITY_CONVENTIONS[self.min_visibility]

    def with_batch_size(self, batch_size: int) -> CameraRunConfig:
        return dataclasses.replace(
            self, optim=dataclasses.replace(self.optim, batch_size=batch_size)
        )

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["ground_truth"] = self.ground_truth.to_dict()
        return out

    def to_json(self) -> str:
        """Canonical JSON (sorted keys), stored in checkpoints."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @staticmethod
    def from_dict(data: dict[str, Any]) -> CameraRunConfig:
        """Inverse of :meth:`to_dict` (raises ConfigError / TypeError naming a bad field)."""
        model = dict(data.get("model", {}))
        return CameraRunConfig(
            preset=str(data["preset"]),
            model=CameraModelConfig(
                lift=LiftConfig(**_tuplify(model.get("lift", {}))),
                bev=BevConfig(**_tuplify(model.get("bev", {}))),
                splat=model.get("splat", "index_add"),
            ),
            augment=AugmentConfig(**_tuplify(data.get("augment", {}))),
            optim=CameraOptimConfig(**data.get("optim", {})),
            ground_truth=GroundTruthConfig.from_dict(data.get("ground_truth", {})),
            min_visibility=int(data.get("min_visibility", 1)),
            backbone_weights=str(data.get("backbone_weights", "")),
        )

    @staticmethod
    def from_json(text: str) -> CameraRunConfig:
        return CameraRunConfig.from_dict(json.loads(text))


def _tuplify(data: dict[str, Any]) -> dict[str, Any]:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
