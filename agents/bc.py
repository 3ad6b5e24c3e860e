"""Behaviour cloning: the paper's network regressed onto expert steering (L1 loss, Adam at 1e-2), and the
training loop the pose network shares."""

from __future__ import annotations

import copy
import io
import os
from dataclasses import asdict

import numpy as np
import torch
from tqdm.auto import tqdm

from nerfgym.agents.bc_config import BCConfig, Photometric
from nerfgym.agents.models import DriveNet
from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.io import atomic_write_bytes

POLICY_FORMAT, POLICY_VERSION = "nerfgym.bc_policy", 1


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
        save_network(path, POLICY_FORMAT, POLICY_VERSION, self.net, self.config)

    @classmethod
    def load(cls, path: str | os.PathLike) -> BCPolicy:
        return cls(*load_network(path, POLICY_FORMAT, POLICY_VERSION, "policy"))


def save_network(path: str | os.PathLike, fmt: str, version: int, net: DriveNet, config: dict) -> None:
    """Write a network checkpoint atomically: format, version, the config that produced it, the weights.

    ``config`` must hold ``image_shape`` (H, W); the output count is read from the weights on load."""
    buf = io.BytesIO()
    torch.save({"format": fmt, "format_version": version, "config": config, "state_dict": net.state_dict()}, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_network(path: str | os.PathLike, fmt: str, version: int, what: str) -> tuple[DriveNet, dict]:
    """(network, config) of a checkpoint written by :func:`save_network`; ArtifactError naming the file otherwise."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ArtifactError(f"{path}: {what} checkpoint not found") from None
    except Exception as e:  # torch raises many kinds on a truncated or foreign file
        raise ArtifactError(f"{path}: not a readable {what} checkpoint ({type(e).__name__}: {e})") from None
    got = (data.get("format"), data.get("format_version")) if isinstance(data, dict) else type(data).__name__
    if got != (fmt, version):
        raise ArtifactError(f"{path}: format {got}, expected {fmt!r} version {version}")
    try:
        shape, weights = data["config"]["image_shape"], data["state_dict"]
        net = DriveNet(int(weights["head.4.bias"].shape[0]), shape[0], shape[1],
                       bool(data["config"].get("standardize", False)), int(data["config"].get("downsample", 1)),
                       int(data["config"].get("filters", 8)))
        net.load_state_dict(weights)
    except (KeyError, RuntimeError, TypeError) as e:
        raise ArtifactError(f"{path}: {what} checkpoint's config or weights do not fit the network ({e})") from None
    return net.eval(), data["config"]


def photometric(images: torch.Tensor, config: Photometric, rng: np.random.Generator) -> torch.Tensor:
    """A batch (B, H, W, 3) uint8 with ``config``'s augmentation drawn per image: float in [0, 255].
    Each of brightness, contrast, colour and noise draws only when it is on, so that turning one on leaves the
    others' draws, and the training order, as they were."""
    b = len(images)
    x = images.float()
    if config.brightness:
        x = x * torch.from_numpy(np.exp(rng.normal(0.0, config.brightness, b)).astype(np.float32))[:, None, None, None]
    if config.contrast:
        gain = torch.from_numpy(np.exp(rng.normal(0.0, config.contrast, b)).astype(np.float32))[:, None, None, None]
        mean = x.mean((1, 2, 3), keepdim=True)
        x = mean + (x - mean) * gain
    if config.colour:
        x = x * torch.from_numpy(np.exp(rng.normal(0.0, config.colour, (b, 3))).astype(np.float32))[:, None, None, :]
    if config.noise:
        x = x + torch.from_numpy(rng.normal(0.0, config.noise, x.shape).astype(np.float32))
    return x.clamp(0, 255)


def fit_network(images: np.ndarray, targets: np.ndarray, config: BCConfig, loss: str = "l1",
                progress: bool = True, desc: str = "bc", init: DriveNet | None = None) -> tuple[DriveNet, list[dict]]:
    """Fit the paper's network to (images (N, H, W, 3) uint8, targets (N, K)) with an L1 or L2 loss, from fresh
    weights or from a copy of ``init``'s.

    A ``config.holdout`` share is kept out and reported per epoch as ``val_loss``. Without per-batch augmentation
    (``config.photometric`` off) the trunk's inputs are computed once and held as float32, four times the images'
    memory. Returns the network (in eval mode) and one row per epoch.
    """
    images, targets = np.asarray(images), np.asarray(targets, np.float32).reshape(len(images), -1)
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ConfigError(f"{desc}: images must be (N, H, W, 3) uint8, got {images.shape} {images.dtype}")
    if loss not in ("l1", "l2"):
        raise ConfigError(f"{desc}: loss={loss!r}, expected 'l1' or 'l2'")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    order = rng.permutation(len(images))
    n_val = int(round(config.holdout * len(images)))
    val, train = torch.from_numpy(order[:n_val]), order[n_val:]
    x, y = torch.from_numpy(images), torch.from_numpy(targets)
    net = (DriveNet(targets.shape[1], images.shape[1], images.shape[2], config.standardize, config.downsample,
                    config.filters) if init is None else copy.deepcopy(init))
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    steps = config.epochs * max(1, -(-len(train) // config.batch))
    sched = (torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=config.lr_final)
             if config.lr_final is not None else None)

    def error(pred: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
        d = pred - truth
        return d.abs().mean() if loss == "l1" else d.square().sum(1).mean()

    # without per-batch augmentation the trunk's inputs are the same every epoch: standardised once, not per batch
    fixed = None
    if not config.photometric.on:
        with torch.no_grad():
            fixed = torch.cat([net.inputs(x[a:a + 1024]) for a in range(0, len(x), 1024)])

    def outputs(idx: torch.Tensor, augment: bool = True) -> torch.Tensor:
        if fixed is not None:
            return net.from_inputs(fixed[idx])
        return net(photometric(x[idx], config.photometric, rng) if augment else x[idx])

    history = []
    for epoch in tqdm(range(config.epochs), desc=desc, unit="epoch", disable=not progress):
        net.train()
        perm = train[rng.permutation(len(train))]
        losses = []
        for a in range(0, len(perm), config.batch):
            idx = torch.from_numpy(perm[a:a + config.batch])
            if len(idx) < 2:  # BatchNorm needs two values per channel, and a small input leaves one per image
                continue
            batch_loss = error(outputs(idx), y[idx])
            opt.zero_grad()
            batch_loss.backward()
            opt.step()
            if sched is not None:
                sched.step()
            losses.append(batch_loss.item())
        entry = {"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "lr": opt.param_groups[0]["lr"]}
        if n_val:
            net.eval()
            with torch.no_grad():
                entry["val_loss"] = float(error(outputs(val, augment=False), y[val]))
        history.append(entry)
    return net.eval(), history


def train_bc(images: np.ndarray, actions: np.ndarray, config: BCConfig = BCConfig(),
             progress: bool = True, init: BCPolicy | None = None) -> tuple[BCPolicy, list[dict]]:
    """Fit the steering network to (images (N, H, W, 3) uint8, actions (N, 1)) with the paper's L1 loss, from
    fresh weights or from ``init``'s (fine-tuning); returns the policy and per-epoch losses."""
    net, history = fit_network(images, actions, config, "l1", progress, "bc", None if init is None else init.net)
    cfg = {**asdict(config), "image_shape": list(np.shape(images)[1:3]), "samples": len(images), "history": history}
    return BCPolicy(net, cfg), history
