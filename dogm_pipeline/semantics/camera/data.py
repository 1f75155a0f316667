"""Keyframes as camera samples: the six images with their calibration, read through the
reader (the devkit), and the vehicle target on the BEV grid of the keyframe's flat ego pose.

Targets use the class list of :mod:`dogm_pipeline.categories` through the run's
:class:`~dogm_pipeline.ground_truth.GroundTruthConfig` (coverage >= ``positive_coverage``
is a positive). Visibility: every vehicle box counts, seen or not (LSS's convention).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch.utils.data import Dataset

from dogm_pipeline.errors import DataRootError
from dogm_pipeline.ground_truth import ego_flat_pose, vehicle_coverage
from dogm_pipeline.semantics.camera.augment import ImageTransform, eval_transform, sample_transform
from dogm_pipeline.semantics.camera.config import CameraRunConfig
from dogm_pipeline.semantics.camera.depth_target import (
    NO_DEPTH,
    depth_bin_target,
    lidar_world_points,
)
from dogm_pipeline.semantics.camera.geometry import flat_ego_from_camera
from dogm_pipeline.sensors import CAMERA_CHANNELS, NuScenesReader
from dogm_pipeline.sensors.points import load_lidar_points
from dogm_pipeline.sensors.records import CameraFrame, Keyframe, SceneRecord

#: ImageNet statistics of the EfficientNet trunk (LSS's normalisation), RGB.
IMAGE_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGE_STD = np.array([0.229, 0.224, 0.225], np.float32)


@dataclass(frozen=True, kw_only=True)
class CameraBatch:
    """A batch of keyframes as the network reads them.

    Attributes:
        images: (B, N, 3, H, W) float32 ImageNet-normalised RGB network inputs.
        input_from_image: (B, N, 3, 3) float32 original-image -> input pixels.
        intrinsics: (B, N, 3, 3) float32 original-image intrinsics, pixels.
        ego_from_camera: (B, N, 4, 4) float32 camera -> the keyframe's flat ego frame.
        target: (B, 1, cells, cells) float32 in {0, 1}, vehicles on the BEV grid.
        index: (B,) int64 sample indices in the dataset.
        depth: (B, N, fH, fW) int64 depth-bin targets of the feature pixels from the LiDAR
            (:data:`~dogm_pipeline.semantics.camera.depth_target.NO_DEPTH` everywhere when the
            dataset does not make them).
    """

    images: torch.Tensor
    input_from_image: torch.Tensor
    intrinsics: torch.Tensor
    ego_from_camera: torch.Tensor
    target: torch.Tensor
    index: torch.Tensor
    depth: torch.Tensor

    def to(self, device: torch.device | str) -> CameraBatch:
        return CameraBatch(
            **{k: getattr(self, k).to(device) for k in self.__dataclass_fields__}  # type: ignore[arg-type]
        )

    def geometry(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """The network's arguments: images, input_from_image, intrinsics, ego_from_camera."""
        return self.images, self.input_from_image, self.intrinsics, self.ego_from_camera


def normalise(image: NDArray[np.uint8]) -> NDArray[np.float32]:
    """(H, W, 3) uint8 RGB -> (3, H, W) float32 ImageNet-normalised."""
    x = (image.astype(np.float32) / 255.0 - IMAGE_MEAN) / IMAGE_STD
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def camera_inputs(
    images: Sequence[NDArray[np.uint8]],
    cameras: Sequence[CameraFrame],
    keyframe: Keyframe,
    transforms: Sequence[ImageTransform],
) -> dict[str, NDArray[np.float32]]:
    """Network inputs of one keyframe's cameras: ``images`` (N, 3, H, W), ``input_from_image``
    (N, 3, 3), ``intrinsics`` (N, 3, 3), ``ego_from_camera`` (N, 4, 4), float32."""
    return {
        "images": np.stack(
            [normalise(t.apply(im)) for im, t in zip(images, transforms, strict=True)]
        ),
        "input_from_image": np.stack([t.input_from_image() for t in transforms]).astype(np.float32),
        "intrinsics": np.stack([c.intrinsics for c in cameras]).astype(np.float32),
        "ego_from_camera": np.stack([flat_ego_from_camera(c, keyframe) for c in cameras]).astype(
            np.float32
        ),
    }


def keyframe_target(keyframe: Keyframe, run: CameraRunConfig) -> NDArray[np.float32]:
    """(cells, cells) float32 in {0, 1}: cells whose vehicle coverage reaches the positive
    coverage, on the BEV grid centred on the keyframe's flat ego pose, of the boxes the
    run's ``min_visibility`` keeps."""
    gt = run.ground_truth
    if run.min_visibility > 1:  # FIERY's convention: boxes seen too little are background
        keyframe = dataclasses.replace(
            keyframe,
            boxes=tuple(
                b
                for b in keyframe.boxes
                if b.visibility_level == 0 or b.visibility_level >= run.min_visibility
            ),
        )
    coverage = vehicle_coverage(keyframe, run.model.bev.grid, ego_flat_pose(keyframe), gt)
    return (coverage >= gt.positive_coverage).astype(np.float32)


class CameraKeyframes(Dataset):
    """Every keyframe of the chosen scenes as one sample.

    Args:
        reader: the dataroot's reader.
        run: the camera run (input size, BEV grid, augmentation, ground truth).
        splits: scene splits to take (None: every scene).
        augment: draw LSS's augmentation and drop cameras (training); else the fixed
            evaluation transform and all six cameras.
        max_keyframes: keep only the first N keyframes (in scene order).
        depth_targets: also make the LiDAR depth-bin targets of the feature pixels
            (training with ``optim.depth_weight > 0``); else they are all ``NO_DEPTH``.
        seed: seed of the augmentation.

    The augmentation of a sample is drawn from (``seed``, epoch, index) alone (the training
    loop calls :meth:`set_epoch`): the same in any DataLoader worker and after a resume,
    whatever the number of workers.
    """

    def __init__(
        self,
        reader: NuScenesReader,
        run: CameraRunConfig,
        *,
        splits: Sequence[str] | None = None,
        augment: bool = False,
        max_keyframes: int | None = None,
        depth_targets: bool = False,
        seed: int = 0,
    ):
        self.reader = reader
        self.seed = int(seed)
        self.epoch = 0
        self.run = run
        self.augment = augment
        self.depth_targets = depth_targets
        names = [
            n for n in reader.scene_names() if splits is None or reader.split_of_scene(n) in splits
        ]
        self.refs: list[tuple[str, int]] = [
            (n, k) for n in names for k in range(len(reader.sample_tokens(n)))
        ][:max_keyframes]
        self._scenes: dict[str, SceneRecord] = {}

    def __len__(self) -> int:
        return len(self.refs)

    def set_epoch(self, epoch: int) -> None:
        """The epoch whose augmentation :meth:`__getitem__` draws."""
        self.epoch = int(epoch)

    def keyframe(self, i: int) -> Keyframe:
        name, k = self.refs[i]
        if name not in self._scenes:
            self._scenes[name] = self.reader.scene(name, lidar_rate="keyframes")
        return self._scenes[name].keyframes[k]

    def cameras(self, keyframe: Keyframe) -> tuple[CameraFrame, ...]:
        cams = self.reader.cameras(keyframe.sample_token)
        if len(cams) != len(CAMERA_CHANNELS):
            raise DataRootError(
                f"sample {keyframe.sample_token} has {len(cams)} of the {len(CAMERA_CHANNELS)} "
                "cameras; the camera model needs all six (was the world written --no-cameras?)"
            )
        return cams

    def __getitem__(self, i: int) -> dict[str, Any]:
        keyframe = self.keyframe(i)
        cams = self.cameras(keyframe)
        lift, aug = self.run.model.lift, self.run.augment
        if self.augment:
            rng = np.random.default_rng((self.seed, self.epoch, i))
            keep = np.sort(rng.choice(len(cams), size=aug.cameras_kept, replace=False))
            cams = tuple(cams[j] for j in keep)
            transforms = [sample_transform((c.width_px, c.height_px), lift, aug, rng) for c in cams]
        else:
            transforms = [eval_transform((c.width_px, c.height_px), lift, aug) for c in cams]
        images = [self.reader.load_image(c) for c in cams]
        sample: dict[str, Any] = camera_inputs(images, cams, keyframe, transforms)
        sample["target"] = keyframe_target(keyframe, self.run)[None]
        sample["index"] = i
        fh, fw = lift.feature_shape
        depth = np.full((len(cams), fh, fw), NO_DEPTH, dtype=np.int64)
        if self.depth_targets:
            points = lidar_world_points(keyframe, load_lidar_points(keyframe.lidar))
            for j, (cam, t) in enumerate(zip(cams, transforms, strict=True)):
                depth[j] = depth_bin_target(points, cam, t.input_from_image(), lift)
        sample["depth"] = depth
        return sample


def collate_keyframes(samples: Sequence[dict[str, Any]]) -> CameraBatch:
    """Stack samples of :class:`CameraKeyframes` into a :class:`CameraBatch`."""
    return CameraBatch(
        images=torch.from_numpy(np.stack([s["images"] for s in samples])),
        input_from_image=torch.from_numpy(np.stack([s["input_from_image"] for s in samples])),
        intrinsics=torch.from_numpy(np.stack([s["intrinsics"] for s in samples])),
        ego_from_camera=torch.from_numpy(np.stack([s["ego_from_camera"] for s in samples])),
        target=torch.from_numpy(np.stack([s["target"] for s in samples])),
        index=torch.tensor([s["index"] for s in samples], dtype=torch.int64),
        depth=torch.from_numpy(np.stack([s["depth"] for s in samples])),
    )
