"""LSS's image augmentation: resize, crop, flip, small rotation, as one affine per image.

Every transform is the (3, 3) affine ``input_from_image`` of continuous pixel coordinates
(see :mod:`~dogm_pipeline.semantics.camera.geometry`) of the original image to those of the
network input; the image is warped with exactly that matrix, so geometry and pixels agree by
construction. Training draws the parameters; evaluation and inference use the fixed
:func:`eval_transform` (no flip, no rotation, centred crop, mean bottom crop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.semantics.camera.config import AugmentConfig, LiftConfig


@dataclass(frozen=True, kw_only=True)
class ImageTransform:
    """Resize by ``resize``, crop the input window at ``crop_xy_px`` of the resized image,
    mirror left-right when ``flip``, rotate by ``rotation_deg`` about the input's centre.

    Attributes:
        resized_wh_px: (width, height) of the resized image.
        crop_xy_px: top-left corner of the crop in the resized image (may be negative:
            black padding).
    """

    image_wh_px: tuple[int, int]
    resized_wh_px: tuple[int, int]
    crop_xy_px: tuple[int, int]
    input_wh_px: tuple[int, int]
    flip: bool = False
    rotation_deg: float = 0.0

    def resized_to_input(self) -> NDArray[np.float64]:
        """(3, 3) affine of resized-image pixels to input pixels (continuous coordinates)."""
        w, h = self.input_wh_px
        m = np.array([[1.0, 0.0, -self.crop_xy_px[0]], [0.0, 1.0, -self.crop_xy_px[1]], [0, 0, 1]])
        if self.flip:
            m = np.array([[-1.0, 0.0, w], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) @ m
        a = math.radians(self.rotation_deg)
        c, s = math.cos(a), math.sin(a)
        centre = np.array([0.5 * w, 0.5 * h])
        rot = np.eye(3)
        rot[:2, :2] = [[c, -s], [s, c]]
        rot[:2, 2] = centre - rot[:2, :2] @ centre
        return rot @ m

    def input_from_image(self) -> NDArray[np.float64]:
        """(3, 3) float64 affine of original-image pixels to input pixels."""
        sx = self.resized_wh_px[0] / self.image_wh_px[0]
        sy = self.resized_wh_px[1] / self.image_wh_px[1]
        return self.resized_to_input() @ np.diag([sx, sy, 1.0])

    def apply(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """(H, W, 3) uint8 original image -> (h, w, 3) uint8 network input."""
        if image.shape[1::-1] != self.image_wh_px:
            raise ValueError(
                f"image of {image.shape[1]} x {image.shape[0]} px, the transform is for "
                f"{self.image_wh_px[0]} x {self.image_wh_px[1]}"
            )
        resized = cv2.resize(image, self.resized_wh_px, interpolation=cv2.INTER_AREA)
        m = self.resized_to_input()
        # OpenCV puts pixel centres at integers: p' = A p + (A 0.5 + b - 0.5)
        a, b = m[:2, :2], m[:2, 2]
        cv = np.concatenate([a, (a @ [0.5, 0.5] + b - 0.5)[:, None]], axis=1)
        out = cv2.warpAffine(
            resized, cv, self.input_wh_px, flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0)
        )
        return np.asarray(out, dtype=np.uint8)


def _base_scale(image_wh_px: tuple[int, int], lift: LiftConfig) -> float:
    return max(lift.image_height_px / image_wh_px[1], lift.image_width_px / image_wh_px[0])


def _transform(
    image_wh_px: tuple[int, int],
    lift: LiftConfig,
    resize: float,
    bottom_crop: float,
    crop_x_fraction: float,
    flip: bool,
    rotation_deg: float,
) -> ImageTransform:
    w, h = image_wh_px
    new_w, new_h = int(round(w * resize)), int(round(h * resize))
    crop_y = int((1.0 - bottom_crop) * new_h) - lift.image_height_px
    crop_x = int(crop_x_fraction * max(0, new_w - lift.image_width_px))
    return ImageTransform(
        image_wh_px=image_wh_px,
        resized_wh_px=(new_w, new_h),
        crop_xy_px=(crop_x, crop_y),
        input_wh_px=(lift.image_width_px, lift.image_height_px),
        flip=flip,
        rotation_deg=rotation_deg,
    )


def eval_transform(
    image_wh_px: tuple[int, int], lift: LiftConfig, augment: AugmentConfig
) -> ImageTransform:
    """The fixed transform of evaluation and inference: resize to cover the input, crop
    centred across and at the mean bottom crop."""
    return _transform(
        image_wh_px, lift, _base_scale(image_wh_px, lift), augment.eval_bottom_crop, 0.5, False, 0.0
    )


def sample_transform(
    image_wh_px: tuple[int, int],
    lift: LiftConfig,
    augment: AugmentConfig,
    rng: np.random.Generator,
) -> ImageTransform:
    """A training transform drawn from ``rng`` (LSS's sample_augmentation)."""
    base = _base_scale(image_wh_px, lift)
    return _transform(
        image_wh_px,
        lift,
        base * rng.uniform(*augment.resize_range),
        rng.uniform(*augment.bottom_crop_range),
        rng.uniform(0.0, 1.0),
        bool(augment.flip and rng.uniform() < 0.5),
        rng.uniform(-augment.rotation_deg, augment.rotation_deg),
    )
