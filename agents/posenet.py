"""The pose network, the paper's localization model: one image -> the car's pose, trained and predicted.

The paper's network (:class:`~nerfgym.agents.models.DriveNet`) with a pose head (x, y, cos yaw, sin yaw;
L2 loss), fitted by :func:`~nerfgym.agents.bc.fit_network` to images (N, H, W, 3) uint8 rendered at poses
(N, 3) [x [m], y [m], yaw [rad]] (:mod:`nerfgym.agents.poses`). Writes and reads a versioned checkpoint
(``nerfgym.pose_net``) carrying its config and the position scaling.
"""

from __future__ import annotations

import os
from dataclasses import asdict

import numpy as np
import torch

from nerfgym.agents.bc import BCConfig, fit_network, load_network, save_network
from nerfgym.agents.models import DriveNet
from nerfgym.town.routes import wrap_angle

POSE_FORMAT, POSE_VERSION = "nerfgym.pose_net", 1


def pose_targets(poses: np.ndarray, centre, scale: float) -> np.ndarray:
    """Poses (N, 3) -> the network's outputs (N, 4): x, y scaled into about [-1, 1], cos yaw, sin yaw."""
    xy = (poses[:, :2] - np.asarray(centre)) / scale
    return np.concatenate([xy, np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])], 1).astype(np.float32)


class PoseNet:
    """The pose network: images (N, H, W, 3) uint8 -> poses (N, 3) [x, y, yaw] in the world."""

    def __init__(self, net: DriveNet, config: dict) -> None:
        self.net, self.config = net.eval(), config
        self.centre, self.scale = np.asarray(config["centre"], np.float64), float(config["scale"])

    def predict(self, images: np.ndarray, batch: int = 256) -> np.ndarray:
        images = np.asarray(images)
        single = images.ndim == 3
        images = images[None] if single else images
        with torch.no_grad():
            out = np.concatenate([self.net(torch.from_numpy(np.ascontiguousarray(images[a:a + batch]))).numpy()
                                  for a in range(0, len(images), batch)]).astype(np.float64)
        poses = np.stack([out[:, 0] * self.scale + self.centre[0], out[:, 1] * self.scale + self.centre[1],
                          np.arctan2(out[:, 3], out[:, 2])], -1)
        return poses[0] if single else poses

    def error_std(self, images: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(3,) root-mean-square error [m, m, rad] of x, y and yaw on held-out (images, true poses): the
        measurement noise an EKF can assume."""
        err = self.predict(images) - poses
        err[:, 2] = wrap_angle(err[:, 2])
        return np.sqrt(np.mean(err**2, axis=0))

    def save(self, path: str | os.PathLike) -> None:
        save_network(path, POSE_FORMAT, POSE_VERSION, self.net, self.config)

    @classmethod
    def load(cls, path: str | os.PathLike) -> PoseNet:
        return cls(*load_network(path, POSE_FORMAT, POSE_VERSION, "pose network"))


def train_pose(images: np.ndarray, poses: np.ndarray, bounds: tuple[float, float, float, float],
               config: BCConfig | None = None, progress: bool = True) -> tuple[PoseNet, list[dict]]:
    """Fit the pose network to (images (N, H, W, 3) uint8, poses (N, 3)); ``bounds`` (x0, y0, x1, y1) of the
    town set the position scaling. Returns the network and per-epoch losses."""
    config = config or BCConfig()
    centre = [(bounds[0] + bounds[2]) / 2, (bounds[1] + bounds[3]) / 2]
    scale = max(bounds[2] - bounds[0], bounds[3] - bounds[1]) / 2
    cfg = {**asdict(config), "image_shape": list(np.shape(images)[1:3]), "samples": len(images),
           "centre": centre, "scale": scale}
    targets = pose_targets(np.asarray(poses, np.float64), centre, scale)
    net, history = fit_network(images, targets, config, "l2", progress, "pose")
    cfg["history"] = history
    return PoseNet(net, cfg), history
