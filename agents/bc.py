"""Behaviour cloning: the paper's network regressed onto expert steering (L1 loss, Adam at 1e-2)."""

from __future__ import annotations

import io
import os
from dataclasses import asdict, dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from nerfgym.agents.models import DriveNet
from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.io import atomic_write_bytes

POLICY_FORMAT, POLICY_VERSION = "nerfgym.bc_policy", 1


@dataclass(frozen=True)
class BCConfig:
    epochs: int = 100
    """Passes over the training split."""
    lr: float = 1e-2
    """Adam learning rate."""
    batch: int = 64
    """Images per step."""
    holdout: float = 0.1
    """Share of the data kept out of training to report the validation loss."""
    seed: int = 0

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch < 1 or not 0 <= self.holdout < 1 or not self.lr > 0:
            raise ConfigError(f"BCConfig: epochs, batch >= 1, lr > 0 and holdout in [0, 1) expected, got {self}")


class BCPolicy:
    """A trained steering network with SB3's ``predict`` interface (so ``evaluate_policy`` runs it)."""

    def __init__(self, net: DriveNet, config: dict) -> None:
        self.net, self.config = net.eval(), config

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """observation (H, W, 3) or (N, H, W, 3) uint8 -> (actions (1,) or (N, 1) float32 in [-1, 1], None)."""
        obs = np.asarray(observation)
        batch = obs[None] if obs.ndim == 3 else obs
        with torch.no_grad():
            out = self.net(torch.from_numpy(np.ascontiguousarray(batch))).clamp(-1, 1).numpy().astype(np.float32)
        return (out[0] if obs.ndim == 3 else out), None

    def save(self, path: str | os.PathLike) -> None:
        buf = io.BytesIO()
        torch.save({"format": POLICY_FORMAT, "format_version": POLICY_VERSION, "config": self.config,
                    "state_dict": self.net.state_dict()}, buf)
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike) -> BCPolicy:
        try:
            data = torch.load(path, map_location="cpu", weights_only=True)
        except FileNotFoundError:
            raise ArtifactError(f"{path}: policy checkpoint not found") from None
        except Exception as e:  # torch raises many kinds on a truncated or foreign file
            raise ArtifactError(f"{path}: not a readable policy checkpoint ({type(e).__name__}: {e})") from None
        got = (data.get("format"), data.get("format_version")) if isinstance(data, dict) else type(data).__name__
        if got != (POLICY_FORMAT, POLICY_VERSION):
            raise ArtifactError(f"{path}: format {got}, expected {POLICY_FORMAT!r} version {POLICY_VERSION}")
        shape = data["config"]["image_shape"]
        net = DriveNet(1, shape[0], shape[1])
        net.load_state_dict(data["state_dict"])
        return cls(net, data["config"])


def train_bc(images: np.ndarray, actions: np.ndarray, config: BCConfig = BCConfig(),
             progress: bool = True) -> tuple[BCPolicy, list[dict]]:
    """Fit the network to (images (N, H, W, 3) uint8, actions (N, 1)); returns the policy and per-epoch losses."""
    images, actions = np.asarray(images), np.asarray(actions, np.float32).reshape(len(images), -1)
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ConfigError(f"train_bc: images must be (N, H, W, 3) uint8, got {images.shape} {images.dtype}")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    order = rng.permutation(len(images))
    n_val = int(round(config.holdout * len(images)))
    val, train = order[:n_val], order[n_val:]
    x, y = torch.from_numpy(images), torch.from_numpy(actions)
    net = DriveNet(actions.shape[1], images.shape[1], images.shape[2])
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    history = []
    for epoch in tqdm(range(config.epochs), desc="bc", unit="epoch", disable=not progress):
        net.train()
        perm = train[rng.permutation(len(train))]
        losses = []
        for a in range(0, len(perm), config.batch):
            idx = torch.from_numpy(perm[a:a + config.batch])
            loss = (net(x[idx]) - y[idx]).abs().mean()  # L1, as the paper
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        entry = {"epoch": epoch + 1, "train_l1": float(np.mean(losses))}
        if n_val:
            net.eval()
            with torch.no_grad():
                entry["val_l1"] = float((net(x[torch.from_numpy(val)]) - y[torch.from_numpy(val)]).abs().mean())
        history.append(entry)
    cfg = {**asdict(config), "image_shape": list(images.shape[1:3]), "samples": len(images), "history": history}
    return BCPolicy(net, cfg), history
