"""The paper's network: five 3x3 conv layers of 8 filters with BatchNorm and ReLU, then two fully
connected layers of 64, then a head (steering: 1 output; pose: x, y, cos yaw, sin yaw)."""

from __future__ import annotations

import torch
from torch import nn


def conv_trunk(in_channels: int = 3) -> nn.Sequential:
    """(B, C, H, W) float in [0, 1] -> (B, 8 * H/32 * W/32): five stride-2 conv + BN + ReLU blocks."""
    layers: list[nn.Module] = []
    for i in range(5):
        layers += [nn.Conv2d(in_channels if i == 0 else 8, 8, 3, stride=2, padding=1), nn.BatchNorm2d(8), nn.ReLU()]
    return nn.Sequential(*layers, nn.Flatten())


class DriveNet(nn.Module):
    """images (B, H, W, 3) uint8 -> (B, outputs)."""

    def __init__(self, outputs: int, height: int = 64, width: int = 64) -> None:
        super().__init__()
        self.trunk = conv_trunk()
        with torch.no_grad():
            n = self.trunk(torch.zeros(1, 3, height, width)).shape[1]
        self.head = nn.Sequential(nn.Linear(n, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, outputs))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images.permute(0, 3, 1, 2).float() / 255.0
        return self.head(self.trunk(x))

