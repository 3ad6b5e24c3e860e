"""Behaviour cloning from field views only, then driving in the reference town ("the real world").

Per route, as in the paper: expert demos driven in the baked field (with a little steering noise),
plus perturbation views (Algorithm 2: off-path poses labelled with recovery steering), train the
paper's 5-conv network (L1, Adam 1e-2); the same with the demos alone; then each policy drives
the route from its start in the reference town. No safety driver yet: an episode ends when the
car leaves the road (or reaches the end, or the time limit).

Run: python examples/behaviour_cloning.py --views 2000 --epochs 20
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.augment import AugmentConfig, augmentation_views
from nerfgym.agents.bc import BCConfig, train_bc
from nerfgym.agents.demos import collect_demos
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
    return {"progress": round(float(info["progress"]), 3), "success": bool(info["is_success"]),
            "lateral_rmse_m": round(float(np.sqrt(np.mean(np.square(lateral)))), 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--views", type=int, default=2000, help="perturbed views per route")
    parser.add_argument("--demos", type=int, default=3, help="expert episodes per route")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    for route in sorted(NAMED_ROUTES):
        t0 = time.perf_counter()
        env = gym.make("NerfCity-v0", route=route, start=0.0)
        demos = collect_demos(env, args.demos, seed=args.seed, noise=0.1)
        aug = augmentation_views(env, AugmentConfig(views=args.views, seed=args.seed))
        data = {"demos only": (demos["images"], demos["actions"]),
                "demos + perturbations": (np.concatenate([demos["images"], aug["images"]]),
                                          np.concatenate([demos["actions"], aug["actions"]]))}
        for name, (images, actions) in data.items():
            policy, history = train_bc(images, actions, BCConfig(epochs=args.epochs, seed=args.seed), progress=False)
            result = drive(policy, route, "reference")
            print(f"{route:7s} {name:22s} {len(images):5d} images, val L1 {history[-1]['val_l1']:.3f} -> "
                  f"reference town: {result}", flush=True)
        print(f"  ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
