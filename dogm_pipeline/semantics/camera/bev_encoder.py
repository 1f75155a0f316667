"""Shoot: the BEV encoder that turns the splatted features into one vehicle logit per cell.

``resnet18`` is LSS's BevEncode: a 7x7 stride-2 stem, ResNet-18 layers 1-3 (trained from
scratch; written out here, torchvision does not import on every machine), upsampling by 4
joined with layer 1, upsampling by 2 to the input grid. ``tiny`` keeps the shape of it with
two stride-2 stages and one skip.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from dogm_pipeline.semantics.camera.config import BevConfig
from dogm_pipeline.semantics.camera.image_encoder import Up, _conv_bn_relu


class BasicBlock(nn.Module):
    """ResNet's two 3x3 convolutions with an identity (or 1x1 stride-s) shortcut."""

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.downsample: nn.Module | None = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        return self.relu(self.bn2(self.conv2(out)) + identity)


def _layer(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(BasicBlock(cin, cout, stride), BasicBlock(cout, cout))


class ResNetBevEncoder(nn.Module):
    """(B, C, H, W) -> (B, 1, H, W) logits, LSS's BevEncode."""

    def __init__(self, cin: int):
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(cin, 64, 7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(64),
            nn.ReLU(inplace=True),
        )
        self.layer1 = _layer(64, 64, 1)
        self.layer2 = _layer(64, 128, 2)
        self.layer3 = _layer(128, 256, 2)
        self.up1 = Up(64 + 256, 256, scale=4)
        self.up2 = nn.Sequential(
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=True),
            _conv_bn_relu(256, 128),
            nn.Conv2d(128, 1, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x1 = self.layer1(self.stem(x))
        x = self.layer3(self.layer2(x1))
        return self.up2(self.up1(x, x1))


class TinyBevEncoder(nn.Module):
    """(B, C, H, W) -> (B, 1, H, W) logits: two stride-2 stages, one skip, upsampling."""

    def __init__(self, cin: int, channels: tuple[int, ...]):
        super().__init__()
        c1, c2 = channels
        self.stage1 = nn.Sequential(_conv_bn_relu(cin, c1, stride=2), _conv_bn_relu(c1, c1))
        self.stage2 = nn.Sequential(_conv_bn_relu(c1, c2, stride=2), _conv_bn_relu(c2, c2))
        self.up = Up(c1 + c2, c1, scale=2)
        self.head = nn.Sequential(
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=True),
            nn.Conv2d(c1, 1, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x1 = self.stage1(x)
        return self.head(self.up(self.stage2(x1), x1))


#: Initial vehicle probability of every cell: the logit's bias starts at its log-odds, so
#: that training does not spend its first steps learning that most cells are empty.
PRIOR_PROBABILITY = 0.01


def build_bev_encoder(bev: BevConfig, cin: int) -> nn.Module:
    encoder: nn.Module = (
        ResNetBevEncoder(cin)
        if bev.encoder == "resnet18"
        else TinyBevEncoder(cin, bev.encoder_channels)
    )
    head = [m for m in encoder.modules() if isinstance(m, nn.Conv2d)][-1]
    assert head.out_channels == 1 and head.bias is not None
    nn.init.constant_(head.bias, math.log(PRIOR_PROBABILITY / (1.0 - PRIOR_PROBABILITY)))
    return encoder
