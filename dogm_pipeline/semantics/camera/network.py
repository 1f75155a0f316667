"""The camera semantics network: lift (image encoder), geometry, splat, shoot (BEV encoder)."""

from __future__ import annotations

import torch
from torch import nn

from dogm_pipeline.semantics.camera.bev_encoder import build_bev_encoder
from dogm_pipeline.semantics.camera.config import CameraModelConfig
from dogm_pipeline.semantics.camera.geometry import ego_points, frustum
from dogm_pipeline.semantics.camera.image_encoder import ImageEncoder
from dogm_pipeline.semantics.camera.splat import splat


class LiftSplatShoot(nn.Module):
    """Six (or N) camera images of a keyframe -> vehicle logits on its BEV grid.

    Args:
        config: the network.
        backbone_weights: local weights file of the EfficientNet trunk ('' for none).
    """

    #: (D, fH, fW, 3) the frustum of :func:`frustum` (a buffer: it follows the device)
    frustum: torch.Tensor

    def __init__(self, config: CameraModelConfig, backbone_weights: str = ""):
        super().__init__()
        self.config = config
        self.encoder = ImageEncoder(config.lift, backbone_weights)
        self.register_buffer("frustum", frustum(config.lift), persistent=False)
        self.bev_encoder = build_bev_encoder(config.bev, config.lift.context_channels)

    def bev_features(
        self,
        images: torch.Tensor,
        input_from_image: torch.Tensor,
        intrinsics: torch.Tensor,
        ego_from_camera: torch.Tensor,
    ) -> torch.Tensor:
        """(B, C, cells, cells) float32 splatted features (arguments as in :meth:`forward`)."""
        b, n = images.shape[:2]
        _, lifted = self.encoder(images.flatten(0, 1))
        c = lifted.shape[1]
        feats = lifted.reshape(b, n, c, -1).permute(0, 1, 3, 2).reshape(b, -1, c)
        with torch.autocast(images.device.type, enabled=False):
            points = ego_points(self.frustum, input_from_image, intrinsics, ego_from_camera)
            return splat(points.reshape(b, -1, 3), feats, self.config.bev, self.config.splat)

    def forward(
        self,
        images: torch.Tensor,
        input_from_image: torch.Tensor,
        intrinsics: torch.Tensor,
        ego_from_camera: torch.Tensor,
    ) -> torch.Tensor:
        """Vehicle logits.

        Args:
            images: (B, N, 3, H, W) float32, ImageNet-normalised RGB network inputs.
            input_from_image: (B, N, 3, 3) original-image pixels -> input pixels.
            intrinsics: (B, N, 3, 3) original-image intrinsics, pixels.
            ego_from_camera: (B, N, 4, 4) camera -> the keyframe's flat ego frame, metres.

        Returns:
            (B, 1, cells, cells) logits on the BEV grid (rows back, columns right).
        """
        return self.bev_encoder(
            self.bev_features(images, input_from_image, intrinsics, ego_from_camera)
        )
