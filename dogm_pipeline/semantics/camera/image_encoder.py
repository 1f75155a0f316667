"""Lift: per feature pixel, a softmax over the depth bins and C context features; their outer
product is the frustum's features (LSS's CamEncode)."""

from __future__ import annotations

from pathlib import Path

import torch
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


class ImageEncoder(nn.Module):
    """(B, 3, H, W) normalised images -> (B, D, fH, fW) depth probabilities and the lifted
    (B, C, D, fH, fW) frustum features ``depth * context``."""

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
        self.depth_net = nn.Conv2d(
            int(trunk.out_channels), lift.depth_bins + lift.context_channels, 1
        )

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.depth_net(self.trunk(images))
        d = self.lift.depth_bins
        depth = x[:, :d].softmax(dim=1)
        context = x[:, d:]
        return depth, depth.unsqueeze(1) * context.unsqueeze(2)
