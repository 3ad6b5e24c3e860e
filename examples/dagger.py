"""DAgger in the baked field, judged in the reference town after every iteration, over seeds.

Per seed: behaviour cloning on a few expert demos of one route in the field (and ``--views`` perturbation views,
as Table II's Ours), then DAgger iterations: drive with the policy (mixed with the expert, beta ** iteration)
from random points of the route, the real car's imperfections on (``RealCar``: latency, trim, jitter, camera),
label every frame with the expert, aggregate, retrain (from scratch, or ``--warm``: fine-tune the last policy).
After each iteration the policy drives the route in the reference town on the same real car with a safety
driver, as Table II deploys
(:func:`nerfgym.experiments.deploy_row`). Prints one JSON row per seed and iteration, then the mean and standard
deviation over seeds; ``--plot`` draws interventions and course RMSE against the iteration with the expert's
floor (the expert itself on that car); ``--out`` writes the rows (JSON).

Run: python examples/dagger.py --route loop --iterations 3 --steps 66 --views 400 --epochs 15 --seeds 3 [--warm]
[--demos runs/demos.npz | --demos nerfcity/loop-expert-v0] [--minari-id nerfcity/loop-v0] [--policy sb3]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.augment import AugmentConfig, augmentation_views
from nerfgym.agents.bc_config import BCConfig
from nerfgym.agents.dagger import bc_trainer, dagger
from nerfgym.agents.demos import check_dataset_env, collect_demos, load_dataset
from nerfgym.agents.expert import EXPERTS
from nerfgym.envs.realcar import RealCar
from nerfgym.experiments import deploy_row
from nerfgym.experiments.driving import route_arg
from nerfgym.experiments.figures import dagger_figure
from nerfgym.io import write_artifact

METRICS = ("interventions", "course_rmse_deg", "position_rmse_m")


def trainer(kind: str, env, epochs: int, seed: int, warm: bool):
    """DAgger's ``train``: the paper's network by BC, or an SB3 PPO policy (the paper's CNN) fine-tuned by BC."""
    if kind == "bc":
        return bc_trainer(BCConfig(epochs=epochs, seed=seed), warm)
    from stable_baselines3 import PPO

    from nerfgym.agents.sb3 import PaperCNN, sb3_trainer

    base = PPO("CnnPolicy", env, seed=seed, device="cpu", policy_kwargs={"features_extractor_class": PaperCNN}).policy
    return sb3_trainer(base, warm, epochs=epochs, seed=seed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--route", default="loop",
                        help='a named route, or intersections separated by spaces ("0,0 1,0")')
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=2, help="policy rollouts per iteration")
    parser.add_argument("--steps", type=int, default=1000, help="the most steps of one rollout")
    parser.add_argument("--views", type=int, default=0, help="perturbation views of the field to start with too")
    parser.add_argument("--beta", type=float, default=0.5, help="the expert drives a step with beta ** iteration")
    parser.add_argument("--warm", action="store_true", help="fine-tune the last policy instead of a new one")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=1, help="runs with seeds 0 .. N-1")
    parser.add_argument("--expert", choices=sorted(EXPERTS), default="anticipating",
                        help="the expert that drives the demos and labels every frame (ExpertConfig)")
    parser.add_argument("--policy", choices=("bc", "sb3"), default="bc",
                        help="the paper's network by BC, or an SB3 PPO policy fine-tuned by BC (the rl extra)")
    parser.add_argument("--ideal-car", action="store_true", help="no real car's imperfections, in the field or town")
    parser.add_argument("--demos", default=None,
                        help="start from this dataset: an .npz or a Minari id from nerfgym collect (default: drive "
                             "--expert-episodes expert episodes now, per seed)")
    parser.add_argument("--expert-episodes", type=int, default=3, help="expert episodes to start from, without --demos")
    parser.add_argument("--minari-id", help="write each iteration's drives as Minari datasets NAME-dagger{i}-vN "
                                            "(seed 0 only; the minari extra)")
    parser.add_argument("--plot", type=Path, help="write the curve here (PNG)")
    parser.add_argument("--out", type=Path, help="write the rows here (JSON)")
    args = parser.parse_args()

    options = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
    expert = EXPERTS[args.expert]
    car = RealCar.ideal() if args.ideal_car else RealCar()
    env = gym.make("NerfCity-v0", route=route_arg(args.route), start=0.0)  # the demos' and views' field, as Ours'
    drives = gym.make("NerfCity-v0", route=route_arg(args.route), start="random", **car.options())
    floor_run = deploy_row(None, args.route, "reference", None, 0, car, expert=expert)
    floor = {k: floor_run[k] for k in METRICS}
    print(json.dumps({"expert_floor": floor}), flush=True)
    rows = []
    for seed in range(args.seeds):
        if args.demos is None:
            demos = collect_demos(env, args.expert_episodes, seed=seed, noise=0.1, expert=expert)
        else:
            demos, header = load_dataset(args.demos)
            check_dataset_env(demos, header, env, args.demos)
        if args.views:
            views = augmentation_views(env, AugmentConfig(views=args.views), seed)
            demos = {k: np.concatenate([demos[k], views[k]]) for k in ("images", "actions")}

        def in_reference_town(policy, seed=seed) -> dict:
            r = deploy_row(policy, args.route, "reference", None, seed, car)
            return {k: round(r[k], 4) for k in METRICS}

        _, table = dagger(drives, demos["images"], demos["actions"],
                          trainer(args.policy, env, args.epochs, seed, args.warm), iterations=args.iterations,
                          episodes=args.episodes, beta=args.beta, seed=seed, max_steps=args.steps, expert=expert,
                          evaluate=in_reference_town, minari_id=args.minari_id if seed == 0 else None,
                          config={"start": args.demos or f"{args.expert_episodes} expert episodes", **options})
        for row in table:
            rows.append({"seed": seed, **row})
            print(json.dumps(rows[-1]), flush=True)
    for it in range(args.iterations + 1):
        values = {k: np.array([r[k] for r in rows if r["iteration"] == it], np.float64) for k in METRICS}
        print(json.dumps({"iteration": it, **{k: [round(v.mean(), 4), round(v.std(), 4)] for k, v in values.items()}}))
    if args.plot:
        curves = [[r for r in rows if r["seed"] == seed] for seed in range(args.seeds)]
        dagger_figure(args.plot, {args.route: {f"DAgger ({args.policy})": curves}}, {args.route: floor})
    if args.out:
        write_artifact(args.out, "nerfgym.dagger_curve", 1, options, {"rows": rows, "expert_floor": floor})
    print(f"reproduce: python examples/dagger.py --route '{args.route}' --iterations {args.iterations} "
          f"--episodes {args.episodes} --steps {args.steps} --views {args.views} --beta {args.beta} --epochs "
          f"{args.epochs} --seeds {args.seeds} --expert {args.expert} --policy {args.policy}"
          + (" --warm" if args.warm else "") + (" --ideal-car" if args.ideal_car else "")
          + (f" --plot {args.plot}" if args.plot else ""))


if __name__ == "__main__":
    main()
