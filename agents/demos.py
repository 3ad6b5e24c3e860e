"""Expert demonstrations: roll out the expert (optionally with human-like steering noise), record
(image, expert action) pairs, and store them as a versioned dataset file.

File: an .npz of ``images`` (N, H, W, 3) uint8, ``actions`` (N, A) float32 (the expert's clean
command, also where noise was executed), ``poses`` (N, 3) [x, y, yaw], ``episodes`` (N,) int (-1: a
perturbation view) and a JSON ``header`` (format, version, the producing config). The same data can go to
a Minari dataset instead (:mod:`nerfgym.agents.minari_io`, the optional ``minari`` extra); the loader reads
either and validates every array.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from nerfgym.agents.expert import ExpertConfig, Rollout, rollout
from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.io import read_npz_artifact, write_npz_artifact

DEMO_FORMAT, DEMO_VERSION = "nerfgym.demos", 1
ARRAYS = ("images", "actions", "poses", "episodes")


def collect_demos(env, episodes: int, seed: int = 0, noise: float = 0.0, wander: float = 0.0,
                  wander_time: float = 3.0, max_steps: int = 1000, progress: bool = False,
                  expert: ExpertConfig = ExpertConfig()) -> dict:
    """The arrays of a demo dataset (see the module's docstring) from :func:`collect_rollouts`' drives."""
    return demo_arrays(collect_rollouts(env, episodes, seed, noise, wander, wander_time, max_steps, progress, expert))


def collect_rollouts(env, episodes: int, seed: int = 0, noise: float = 0.0, wander: float = 0.0,
                     wander_time: float = 3.0, max_steps: int = 1000, progress: bool = False,
                     expert: ExpertConfig = ExpertConfig()) -> list[Rollout]:
    """Drive ``episodes`` episodes of ``env`` (a single NerfCity env) with the expert (``expert``).

    ``wander``: a human driver's natural wander, the standard deviation [m] of a slow lateral drift (an
    Ornstein-Uhlenbeck offset with time constant ``wander_time`` [s]) that the driver keeps correcting: the
    executed steering follows the route shifted by it. ``noise``: standard deviation of Gaussian noise added to
    the executed steering at every step (an injected perturbation, as DART). The recorded label is always the
    expert's clean action. Episode k resets with seed + k.
    """
    rng = np.random.default_rng(seed)
    human = expert.make(env) if wander else None
    keep = np.exp(-env.unwrapped.config.dt / wander_time)

    def wobble(obs, label: np.ndarray, start: bool) -> np.ndarray:
        if human is not None:  # the driver's line drifts (from the centre line at the start), and is followed
            drift = 0.0 if start else keep * float(human.lateral)
            human.lateral = drift + np.sqrt(1.0 - keep**2) * wander * rng.standard_normal()
            label = human.predict(obs, episode_start=np.array([start]))[0]
        return np.clip(label + rng.normal(0.0, noise, label.shape), -1, 1).astype(np.float32)

    return [rollout(env, wobble, seed=seed + k, max_steps=max_steps, expert=expert)
            for k in tqdm(range(episodes), desc="demos", unit="episode", disable=not progress)]


def demo_arrays(rollouts: list[Rollout]) -> dict:
    """images, actions (the expert's labels), poses and episodes (the rollout's index) of every step."""
    return stack_steps((r.observations[:-1], r.labels, [i["pose"] for i in r.infos[:-1]], k)
                       for k, r in enumerate(rollouts))


def stack_steps(episodes) -> dict:
    """A dataset's arrays from (images, labels, poses, episode) of each episode (labelled steps only)."""
    out: dict[str, list] = {k: [] for k in ARRAYS}
    for images, labels, poses, k in episodes:
        out["images"].append(np.asarray(images))
        out["actions"].append(np.asarray(labels, np.float32).reshape(len(labels), -1))
        out["poses"].append(np.asarray(poses))
        out["episodes"].append(np.full(len(labels), k, np.int64))
    return {k: np.concatenate(v) for k, v in out.items()}


def save_dataset(path: str | os.PathLike, data: dict, config: dict) -> None:
    """Write a demo (or augmentation) dataset atomically, with its format version and config."""
    header = {"format": DEMO_FORMAT, "format_version": DEMO_VERSION, "config": config, "samples": len(data["images"])}
    write_npz_artifact(path, header, {k: np.asarray(data[k]) for k in ARRAYS if k in data}, compress=True)


def load_dataset(source: str | os.PathLike) -> tuple[dict, dict]:
    """(arrays, header) of a dataset: an .npz written by :func:`save_dataset`, or the id of a local Minari
    dataset written by :func:`nerfgym.agents.minari_io.save_minari` (with its perturbation views, if any).
    ArtifactError on anything amiss."""
    path = Path(source)
    if path.suffix != ".npz" and not path.exists() and re.fullmatch(r"[\w/.-]+-v\d+", str(source)):
        from nerfgym.agents.minari_io import load_minari

        episodes, header = load_minari(str(source))
        data = stack_steps(episodes)
    else:
        header, data = read_npz_artifact(path, DEMO_FORMAT, DEMO_VERSION, "dataset")
    for k in ("images", "actions"):
        if k not in data:
            raise ArtifactError(f"{path}: array {k!r} missing")
    n = len(data["images"])
    if data["images"].dtype != np.uint8 or data["images"].ndim != 4 or data["images"].shape[-1] != 3:
        raise ArtifactError(f"{path}: array 'images' is {data['images'].shape} {data['images'].dtype}, "
                            "expected (N, H, W, 3) uint8")
    for k, v in data.items():
        if len(v) != n:
            raise ArtifactError(f"{path}: array {k!r} has {len(v)} rows, 'images' has {n}")
    return data, header


def check_dataset_env(data: dict, header: dict, env, source: str | os.PathLike) -> None:
    """ConfigError unless the dataset from ``source`` (as :func:`load_dataset` returns it) was driven on ``env``'s
    route with its image size: a policy trained on it would otherwise drive another road, or not run."""
    want, got = env.unwrapped.config, header.get("config", {}).get("env", {})
    route = got.get("route", want.route)
    route = tuple(route) if isinstance(route, list) else route  # JSON has no tuples
    shape = tuple(data["images"].shape[1:3])
    if shape != (want.height, want.width) or route != want.route:
        raise ConfigError(f"{source}: recorded on route {route!r} with {shape[1]}x{shape[0]} images, but the env "
                          f"drives route {want.route!r} with {want.width}x{want.height} images")
