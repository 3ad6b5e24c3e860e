"""Agents' throughput, each against a peer in the same run.

1. Behaviour-cloning training, images/s: the paper's network (5 conv of 8 filters, two FC of 64, L1,
   Adam) on batches of 64 images 64x64; peer: SB3's default image extractor (``NatureCNN``, what
   ``CnnPolicy`` uses) with the same head, loss, optimiser and batches.
   And the pose network's training (inputs standardised, as Table I's): each image standardised once per fit
   (what ``fit_network`` does without per-batch augmentation); peer: standardised in every batch's forward.
2. Perturbation augmentation, views/s: perturbed poses rendered from the baked field in batches of 64
   and labelled with recovery steering (``augmentation_views``); peer: the same poses rendered by the
   reference town's renderer (Embree ray casting through trimesh, shaded).

Run: python benchmarks/bench_agents.py [--images 2048] [--views 512]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.augment import AugmentConfig, augmentation_views, perturbed_poses
from nerfgym.agents.models import DriveNet

COMMAND = "python benchmarks/bench_agents.py"


class NatureNet(nn.Module):
    """SB3's NatureCNN trunk with the paper's head: the peer of DriveNet."""

    def __init__(self, height: int, width: int) -> None:
        super().__init__()
        from gymnasium import spaces
        from stable_baselines3.common.torch_layers import NatureCNN

        self.trunk = NatureCNN(spaces.Box(0, 255, (3, height, width), np.uint8), features_dim=512)
        self.head = nn.Sequential(nn.Linear(512, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 1))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.head(self.trunk(images.permute(0, 3, 1, 2).float() / 255.0))


def train_rate(net: nn.Module, images: torch.Tensor, labels: torch.Tensor, batch: int = 64,
               forward: Callable[[torch.Tensor], torch.Tensor] | None = None) -> float:
    """Images per second of L1 + Adam training steps over the images, after one warm-up pass."""
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    net.train()
    forward = forward or net

    def one_pass() -> None:
        for a in range(0, len(images), batch):
            loss = (forward(images[a:a + batch]) - labels[a:a + batch]).abs().mean()
            opt.zero_grad()
            loss.backward()
            opt.step()

    one_pass()
    t0 = time.perf_counter()
    one_pass()
    return len(images) / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=2048)
    parser.add_argument("--views", type=int, default=512)
    args = parser.parse_args()
    torch.manual_seed(0)

    env = gym.make("NerfCity-v0")
    cfg = AugmentConfig(views=args.views)
    augmentation_views(env, AugmentConfig(views=64), seed=1)  # compile the renderer
    t0 = time.perf_counter()
    data = augmentation_views(env, cfg)
    ours_views = args.views / (time.perf_counter() - t0)
    city = env.unwrapped
    poses = perturbed_poses(env, cfg)[0]
    city.views(poses[:8], "reference")  # build the reference scene
    t0 = time.perf_counter()
    city.views(poses, "reference")
    peer_views = args.views / (time.perf_counter() - t0)

    reps = -(-args.images // len(data["images"]))
    images = torch.from_numpy(np.concatenate([data["images"]] * reps)[:args.images])
    labels = torch.from_numpy(np.concatenate([data["actions"]] * reps)[:args.images])
    ours_train = train_rate(DriveNet(1), images, labels)
    peer_train = train_rate(NatureNet(64, 64), images, labels)
    pose = DriveNet(1, standardize=True)
    per_batch = train_rate(pose, images, labels)
    with torch.no_grad():
        inputs = pose.inputs(images)
    once = train_rate(pose, inputs, labels, forward=pose.from_inputs)

    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    print(f"BC training, batch 64, 64x64: paper network {ours_train:7.0f} images/s | SB3 NatureCNN (peer) "
          f"{peer_train:7.0f} images/s | ratio {ours_train / peer_train:.1f}x")
    print(f"pose training, standardised:   once per fit {once:7.0f} images/s | in every batch (peer) "
          f"{per_batch:7.0f} images/s | ratio {once / per_batch:.2f}x")
    print(f"augmentation views, 64x64:     baked field {ours_views:7.0f} views/s  | reference renderer (peer) "
          f"{peer_views:7.0f} views/s  | ratio {ours_views / peer_views:.2f}x")
    print(f"reproduce: {COMMAND} --images {args.images} --views {args.views}")


if __name__ == "__main__":
    main()
