"""The named camera models.

- ``lss``: the paper's network (EfficientNet-B0 trunk, built with random weights unless a
  local weights file is given; 128 x 352 input; 41 depth bins 4-45 m; C = 64; BEV 100 m x
  100 m at 0.5 m; ResNet-18 BEV encoder from scratch).
- ``tiny``: the same lift, splat and depth bins with a stride-8 CNN trunk on 64 x 176 images,
  C = 16, the ground-depth prior of the depth head, and a two-stage BEV encoder on a
  100 m x 100 m grid of 1 m cells; Adam 3e-3 with a 50-step warm-up and a cosine decay over
  the run, BCE pos_weight 4 plus a soft-Dice term of weight 1 (docs/semantics.md says why):
  trains on two CPU cores.
"""

from __future__ import annotations

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.semantics.camera.config import (
    BevConfig,
    CameraModelConfig,
    CameraOptimConfig,
    CameraRunConfig,
    LiftConfig,
)

PRESETS: dict[str, CameraRunConfig] = {
    "lss": CameraRunConfig(preset="lss"),
    "tiny": CameraRunConfig(
        preset="tiny",
        model=CameraModelConfig(
            lift=LiftConfig(
                trunk="tiny",
                image_height_px=64,
                image_width_px=176,
                feature_stride=8,
                context_channels=16,
                trunk_channels=(16, 32, 64),
                ground_prior=True,
            ),
            bev=BevConfig(cells=100, resolution_m=1.0, encoder="tiny", encoder_channels=(24, 48)),
        ),
        optim=CameraOptimConfig(
            learning_rate=3e-3,
            batch_size=4,
            lr_schedule="cosine",
            warmup_steps=50,
            pos_weight=4.0,
            dice_weight=1.0,
        ),
    ),
}


def camera_preset(name: str) -> CameraRunConfig:
    """The named preset.

    Raises:
        ConfigError: unknown name (the message lists the presets).
    """
    key = name.strip().lower()
    if key not in PRESETS:
        raise ConfigError(f"unknown camera preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[key]
