"""DAgger in the baked field, judged in the reference town after every iteration.

Starts from behaviour cloning on a few expert demos of one route, then iterates: drive with the
policy (mixed with the expert, beta = 0.5 ** iteration), label every frame with the expert,
aggregate, retrain. Prints one row per iteration: data size, the policy's share of the driving,
and the policy's drive in the reference town with a safety driver (interventions, path RMSE), as
the driving experiment deploys (:func:`nerfgym.experiments.deploy_row`).

Run: python examples/dagger.py --route loop --iterations 3 [--demos runs/demos.npz | --demos nerfcity/loop-expert-v0]
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.bc import BCConfig
from nerfgym.agents.dagger import dagger
from nerfgym.agents.demos import check_dataset_env, collect_demos, load_dataset
from nerfgym.experiments import deploy_row
from nerfgym.experiments.driving import route_arg


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--route", default="loop",
                        help='a named route, or intersections separated by spaces ("0,0 1,0")')
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=2, help="policy rollouts per iteration")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--demos", default=None,
                        help="start from this dataset: an .npz or a Minari id from nerfgym collect (default: drive "
                             "--expert-episodes expert episodes now)")
    parser.add_argument("--expert-episodes", type=int, default=3, help="expert episodes to start from, without --demos")
    args = parser.parse_args()

    env = gym.make("NerfCity-v0", route=route_arg(args.route), start=0.0)
    if args.demos is None:
        demos = collect_demos(env, args.expert_episodes, seed=args.seed, noise=0.1)
    else:
        demos, header = load_dataset(args.demos)
        check_dataset_env(demos, header, env, args.demos)

    def in_reference_town(policy) -> dict:
        r = deploy_row(policy, args.route, "reference", None, args.seed)
        return {k: round(r[k], 4) for k in ("interventions", "position_rmse_m", "course_rmse_deg")}

    _, table = dagger(env, demos["images"], demos["actions"], iterations=args.iterations, episodes=args.episodes,
                      bc=BCConfig(epochs=args.epochs, seed=args.seed), seed=args.seed, evaluate=in_reference_town)
    for row in table:
        print(json.dumps(row))


if __name__ == "__main__":
    main()
