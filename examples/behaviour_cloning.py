"""Behaviour cloning from field views only, then driving in the reference town ("the real world").

Per route, as in the paper: expert demos driven in the baked field (with a little steering noise),
plus perturbation views (Algorithm 2: off-path poses labelled with recovery steering), train the
paper's 5-conv network (L1, Adam 1e-2); the same with the demos alone; then each policy drives
the route from its start in the reference town with a safety driver, who puts the car back on the
route whenever it strays (``nerfgym.agents.deploy``): interventions and path RMSE per route.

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
from nerfgym.agents.deploy import deploy
from nerfgym.town.routes import NAMED_ROUTES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--views", type=int, default=2000, help="perturbed views per route")
    parser.add_argument("--lateral-std", type=float, default=AugmentConfig.lateral_std, help="[m]")
    parser.add_argument("--heading-std", type=float, default=AugmentConfig.heading_std, help="[rad]")
    parser.add_argument("--wrong-side", type=float, default=AugmentConfig.wrong_side, help="share in the oncoming lane")
    parser.add_argument("--demos", type=int, default=3, help="expert episodes per route")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    for route in sorted(NAMED_ROUTES):
        t0 = time.perf_counter()
        env = gym.make("NerfCity-v0", route=route, start=0.0)
        demos = collect_demos(env, args.demos, seed=args.seed, noise=0.1)
        aug = augmentation_views(env, AugmentConfig(views=args.views, lateral_std=args.lateral_std,
                                                    heading_std=args.heading_std, wrong_side=args.wrong_side,
                                                    seed=args.seed))
        data = {"demos only": (demos["images"], demos["actions"]),
                "demos + perturbations": (np.concatenate([demos["images"], aug["images"]]),
                                          np.concatenate([demos["actions"], aug["actions"]]))}
        for name, (images, actions) in data.items():
            policy, history = train_bc(images, actions, BCConfig(epochs=args.epochs, seed=args.seed), progress=False)
            r = deploy(policy, route, "reference")
            print(f"{route:7s} {name:22s} {len(images):5d} images, val L1 {history[-1]['val_loss']:.3f} -> reference "
                  f"town: {r['interventions']:2d} interventions, path RMSE {r['position_rmse_m']:.3f} m "
                  f"{r['yaw_rmse_deg']:.1f} deg", flush=True)
        print(f"  ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
