"""Lift: per feature pixel, a softmax over the depth bins and C context features; their outer
product is the frustum's features (LSS's CamEncode)."""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.semantics.camera.config import LiftConfig


def _conv_bn_relu(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class Up(nn.Module):
    """Upsample ``x1`` to ``x2``'s size, concatenate, two 3x3 conv-BN-ReLU (LSS's Up)."""

    def __init__(self, cin: int, cout: int, scale: int = 2):
        super().__init__()
        self.up = nn.Upsample(scale_factor=scale, mode="bilinear", align_corners=True)
        self.conv = nn.Sequential(_conv_bn_relu(cin, cout), _conv_bn_relu(cout, cout))

    def forward(self, x1: torch.Tensor, x2: torch.Tensor) -> torch.Tensor:
        return self.conv(torch.cat([x2, self.up(x1)], dim=1))


class EfficientNetTrunk(nn.Module):
    """EfficientNet-B0 (efficientnet-pytorch, random weights) to stride 32, upsampled and
    joined with its stride-16 features: (B, 3, H, W) -> (B, 512, H / 16, W / 16)."""

    out_channels = 512

    def __init__(self, weights: str = ""):
        super().__init__()
        from efficientnet_pytorch import EfficientNet

        self.trunk = EfficientNet.from_name("efficientnet-b0")
        if weights:
            load_trunk_weights(self.trunk, Path(weights))
        self.up = Up(320 + 112, self.out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        t = self.trunk
        x = t._swish(t._bn0(t._conv_stem(x)))
        endpoints: list[torch.Tensor] = []
        prev = x
        rate = t._global_params.drop_connect_rate
        for i, block in enumerate(t._blocks):
            x = block(x, drop_connect_rate=rate * i / len(t._blocks) if rate else None)
            if prev.shape[2] > x.shape[2]:
                endpoints.append(prev)
            prev = x
        endpoints.append(x)
        # endpoints[3]: stride 16 (112 channels), endpoints[4]: stride 32 (320 channels)
        return self.up(endpoints[4], endpoints[3])


def load_trunk_weights(trunk: nn.Module, path: Path) -> None:
    """Load a local EfficientNet-B0 state dict (e.g. the ImageNet file of efficientnet-pytorch)
    into ``trunk``; the classifier (``_fc``) may be absent.

    Raises:
        ConfigError: the file is missing, unreadable or holds other weights.
    """
    if not path.is_file():
        raise ConfigError(f"--backbone-weights {path} does not exist; pass a local .pth file")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ConfigError(f"cannot read backbone weights {path}: {exc}") from exc
    if isinstance(state, dict) and "state_dict" in state:
        state = state["state_dict"]
    try:
        missing, unexpected = trunk.load_state_dict(state, strict=False)
    except RuntimeError as exc:
        raise ConfigError(f"{path} does not hold EfficientNet-B0 weights: {exc}") from exc
    missing = [k for k in missing if not k.startswith("_fc.")]
    if missing or unexpected:
        raise ConfigError(
            f"{path} does not fit EfficientNet-B0: missing {missing[:3]}..., unexpected "
            f"{list(unexpected)[:3]}...; pass the efficientnet-b0 state dict"
        )


class TinyTrunk(nn.Module):
    """Stride-2 conv-BN-ReLU stages, each followed by a 3x3 conv-BN-ReLU."""

    def __init__(self, channels: tuple[int, ...]):
        super().__init__()
        layers: list[nn.Module] = []
        cin = 3
        for cout in channels:
            layers += [_conv_bn_relu(cin, cout, stride=2), _conv_bn_relu(cout, cout)]
            cin = cout
        self.body = nn.Sequential(*layers)
        self.out_channels = cin

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body(x)


#: Ground depths are given to the depth head over ``depth_max_m`` and clipped to this.
GROUND_DEPTH_CLIP = 2.0


class ImageEncoder(nn.Module):
    """(B, 3, H, W) normalised images -> (B, D, fH, fW) depth probabilities and the lifted
    (B, C, D, fH, fW) frustum features ``depth * context``.

    With ``lift.ground_prior`` the depth head also reads, per feature pixel, the depth ``g``
    at which its ray meets the ground plane (two channels: ``g / depth_max_m`` clipped to
    :data:`GROUND_DEPTH_CLIP`, and whether ``g`` lies within the bins) through a 3 x 3
    conv-BN-ReLU, and adds ``softplus(gate) * -|d_k - g| / depth_step_m`` to the logit of
    every bin centre ``d_k``, with ``gate`` one more output channel of the head. A
    translation-equivariant trunk cannot know where the ground is in an image that the
    augmentation crops, resizes and rotates; the calibration knows it.
    """

    #: (D,) depth-bin centres, metres (a buffer)
    bin_centres_m: torch.Tensor

    def __init__(self, lift: LiftConfig, backbone_weights: str = ""):
        super().__init__()
        self.lift = lift
        trunk: nn.Module
        if lift.trunk == "efficientnet-b0":
            trunk = EfficientNetTrunk(backbone_weights)
        else:
            if backbone_weights:
                raise ConfigError("--backbone-weights is for the efficientnet-b0 trunk only")
            trunk = TinyTrunk(lift.trunk_channels)
        self.trunk = trunk
        cin = int(trunk.out_channels)
        outputs = lift.depth_bins + lift.context_channels
        self.depth_net: nn.Module
        if lift.ground_prior:
            self.depth_net = nn.Sequential(
                _conv_bn_relu(cin + 2, cin), nn.Conv2d(cin, outputs + 1, 1)
            )
        else:
            self.depth_net = nn.Conv2d(cin, outputs, 1)
        centres = lift.depth_min_m + (torch.arange(lift.depth_bins) + 0.5) * lift.depth_step_m
        self.register_buffer("bin_centres_m", centres.float(), persistent=False)

    def forward(
        self, images: torch.Tensor, ground_depth_m: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Depth probabilities and lifted features.

        Args:
            images: (B, 3, H, W) normalised network inputs.
            ground_depth_m: (B, 1, fH, fW) float32 depth along the optical axis at which each
                feature pixel's ray meets the ground plane (inf where it does not); required
                with ``lift.ground_prior``, ignored without.
        """
        features = self.trunk(images)
        d = self.lift.depth_bins
        if not self.lift.ground_prior:
            x = self.depth_net(features)
            logits = x[:, :d]
        else:
            if ground_depth_m is None:
                raise ValueError("lift.ground_prior needs the ground depth of every pixel")
            g = ground_depth_m.to(features.dtype)
            g_in = (g / self.lift.depth_max_m).clamp(0.0, GROUND_DEPTH_CLIP)
            hits = (g < self.lift.depth_max_m).to(features.dtype)
            x = self.depth_net(torch.cat([features, g_in, hits], dim=1))
            prior = -(self.bin_centres_m[None, :, None, None] - g).abs() / self.lift.depth_step_m
            prior = prior.clamp_min(-float(d))  # rays above the horizon: g = inf
            logits = x[:, :d] + F.softplus(x[:, -1:]) * prior
        depth = logits.softmax(dim=1)
        context = x[:, d : d + self.lift.context_channels]
        return depth, depth.unsqueeze(1) * context.unsqueeze(2)
