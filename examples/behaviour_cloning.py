"""Behaviour cloning from field views only, then driving in the reference town ("the real world").

1. Perturbation views along the route rendered from the baked field, labelled with the expert's
   recovery steering (the paper's Algorithm 2).
2. The paper's 5-conv network trained on them (L1 loss, Adam 1e-2).
3. The policy drives each named route in the reference town; lateral error and the episode's end
   are reported (no safety driver yet: an episode ends when the car leaves the road).

Run: python examples/behaviour_cloning.py --views 3000 --epochs 30
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.augment import AugmentConfig, augmentation_views
from nerfgym.agents.bc import BCConfig, train_bc
from nerfgym.town.routes import NAMED_ROUTES


def drive(policy, route: str, renderer: str, steps: int = 1000) -> dict:
    env = gym.make("NerfCity-v0", route=route, renderer=renderer)
    obs, info = env.reset(seed=0, options={"start": 0.0})
    lateral = []
    for _ in range(steps):
        action, _ = policy.predict(obs)
        obs, _, term, trunc, info = env.step(action)
        lateral.append(info["lateral_error"])
        if term or trunc:
            break
    return {"route": route, "progress": round(float(info["progress"]), 3), "success": bool(info["is_success"]),
            "lateral_rmse_m": round(float(np.sqrt(np.mean(np.square(lateral)))), 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--views", type=int, default=3000, help="perturbed views per route")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    t0 = time.perf_counter()
    data = [augmentation_views(gym.make("NerfCity-v0", route=r), AugmentConfig(views=args.views, seed=args.seed + k))
            for k, r in enumerate(sorted(NAMED_ROUTES))]
    images = np.concatenate([d["images"] for d in data])
    actions = np.concatenate([d["actions"] for d in data])
    print(f"{len(images)} field views rendered in {time.perf_counter() - t0:.0f} s")
    t0 = time.perf_counter()
    policy, history = train_bc(images, actions, BCConfig(epochs=args.epochs, seed=args.seed))
    print(f"trained in {time.perf_counter() - t0:.0f} s: L1 train {history[-1]['train_l1']:.3f}, "
          f"validation {history[-1]['val_l1']:.3f}")
    for renderer in ("field", "reference"):
        for route in sorted(NAMED_ROUTES):
            print(renderer, drive(policy, route, renderer))


if __name__ == "__main__":
    main()
