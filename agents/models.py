"""The paper's network: five 3x3 conv layers of 8 filters with BatchNorm and ReLU, then two fully
connected layers of 64, then a head (steering: 1 output; pose: x, y, cos yaw, sin yaw). ``filters`` widens the
conv layers (a larger encoder, not the paper's)."""

from __future__ import annotations

import torch
from torch import nn


def conv_trunk(in_channels: int = 3, filters: int = 8) -> nn.Sequential:
    """(B, C, H, W) float in [0, 1] -> (B, filters * H/32 * W/32): five stride-2 conv + BN + ReLU blocks of
    ``filters`` filters (8: the paper's)."""
    layers: list[nn.Module] = []
    for i in range(5):
        layers += [nn.Conv2d(in_channels if i == 0 else filters, filters, 3, stride=2, padding=1),
                   nn.BatchNorm2d(filters), nn.ReLU()]
    return nn.Sequential(*layers, nn.Flatten())


class DriveNet(nn.Module):
    """images (B, H, W, 3) uint8 (or float in [0, 255]) -> (B, outputs).

    ``standardize``: each image's channels are brought to zero mean and unit variance (its own statistics) before
    the trunk, so that the network sees the scene's structure rather than its exposure or colour balance.
    ``downsample``: the image is area-averaged by this factor first (the fine detail, where a field differs most
    from the town, is gone); the trunk then sees (H / downsample, W / downsample). ``filters``: filters of each
    conv layer (8: the paper's).
    """

    def __init__(self, outputs: int, height: int = 64, width: int = 64, standardize: bool = False,
                 downsample: int = 1, filters: int = 8) -> None:
        super().__init__()
        self.standardize, self.downsample = standardize, downsample
        self.trunk = conv_trunk(filters=filters)
        n = filters * -(-(height // downsample) // 32) * -(-(width // downsample) // 32)  # stride-2 conv: ceil(n / 2)
        self.head = nn.Sequential(nn.Linear(n, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, outputs))

    def inputs(self, images: torch.Tensor) -> torch.Tensor:
        """What the trunk sees of images (B, H, W, 3): (B, 3, H / downsample, W / downsample) float."""
        x = images.permute(0, 3, 1, 2).float() / 255.0
        if self.downsample > 1:
            x = nn.functional.avg_pool2d(x, self.downsample)
        if self.standardize:
            x = (x - x.mean((2, 3), keepdim=True)) / (x.std((2, 3), keepdim=True) + 1e-3)
        return x

    def from_inputs(self, x: torch.Tensor) -> torch.Tensor:
        """The outputs from what the trunk sees (:meth:`inputs`)."""
        return self.head(self.trunk(x))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.from_inputs(self.inputs(images))

