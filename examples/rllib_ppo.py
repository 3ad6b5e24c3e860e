"""PPO with Ray RLlib on NerfCity-v0, sampled by several env runners.

RLlib's current API stack. The env is registered with :func:`nerfgym.agents.rllib.make_env`, which every env
runner calls: with ``vector_entry_point`` it is nerfgym's batched env, so all of a runner's cars are rendered
in one call, its images scaled to [0, 1] for RLlib's CNN. The model is RLlib's default CNN encoder shaped as
the paper's network (``PAPER_CNN``: five 3x3 stride-2 convolutions of 8 filters, then 64 and 64 units; RLlib's
encoder has no BatchNorm). The PPO hyperparameters are rl-zoo3's file examples/hyperparams/ppo.py, the ones
examples/train_ppo.py uses.

Run: python examples/rllib_ppo.py --runners 2 --iterations 20 --out runs/rllib
It needs the rllib extra, in a virtual environment of its own (see the README).

On a cluster: run ``ray start --head`` on one machine and ``ray start --address HEAD:6379`` on the others.
Then run this with ``--address auto`` and as many ``--runners`` as the cluster has cores to spare.
"""

from __future__ import annotations

import argparse
import runpy
import time
from pathlib import Path

from nerfgym.agents.rllib import PAPER_CNN, make_env
from nerfgym.io import atomic_write_json

ZOO = runpy.run_path(str(Path(__file__).parent / "hyperparams" / "ppo.py"))["hyperparams"]["NerfCity-v0"]


def ppo_config(runners: int = 2, envs_per_runner: int = 4, route: str = "loop", seed: int = 0,
               renderer: str = "surface"):
    """RLlib's PPOConfig for NerfCity-v0: ``runners`` env runners of ``envs_per_runner`` cars each, one
    rollout of ZOO["n_steps"] steps per car per training iteration."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env("NerfCity-v0", make_env)
    fragment = int(ZOO["n_steps"])
    return (PPOConfig()
            .environment("NerfCity-v0", env_config={"route": route, "renderer": renderer})
            .env_runners(num_env_runners=runners, num_envs_per_env_runner=envs_per_runner,
                         gym_env_vectorize_mode="vector_entry_point", rollout_fragment_length=fragment)
            .training(train_batch_size_per_learner=fragment * envs_per_runner * max(runners, 1),
                      minibatch_size=int(ZOO["batch_size"]), num_epochs=int(ZOO["n_epochs"]),
                      lr=ZOO["learning_rate"], gamma=ZOO["gamma"], lambda_=ZOO["gae_lambda"],
                      clip_param=ZOO["clip_range"], entropy_coeff=ZOO["ent_coef"], vf_loss_coeff=ZOO["vf_coef"],
                      grad_clip=ZOO["max_grad_norm"],
                      use_kl_loss=False, vf_clip_param=float("inf"))  # as SB3's PPO: no KL term, no value clip
            .rl_module(model_config=DefaultModelConfig(**PAPER_CNN))
            .debugging(seed=seed))


def train(config, iterations: int, log=print, algo=None) -> tuple[list[dict], object]:
    """Train ``algo`` (default: built from ``config``) for ``iterations``; returns one row per iteration and
    the algorithm."""
    algo = algo or config.build_algo()
    rows, steps, t0 = [], 0, time.perf_counter()
    for it in range(1, iterations + 1):
        result = algo.train()
        runners = result["env_runners"]
        steps += int(runners.get("num_env_steps_sampled", 0))
        rows.append({"iteration": it, "env_steps": steps, "seconds": round(time.perf_counter() - t0, 2),
                     "episode_return_mean": float(runners.get("episode_return_mean", float("nan")))})
        log(f"iteration {it}: {steps} env steps in {rows[-1]['seconds']:.0f} s, "
            f"mean episode return {rows[-1]['episode_return_mean']:.1f}")
    return rows, algo


def main() -> None:
    import ray
    import torch

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runners", type=int, default=2, help="env runners (processes)")
    parser.add_argument("--envs-per-runner", type=int, default=4, help="cars each runner renders in one call")
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--route", default="loop")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--learner-threads", type=int, default=1,
                        help="torch threads of the learner in this process (the env runners take the other cores; "
                             "a learner on every core made training 6x slower on 2 cores)")
    parser.add_argument("--address", default=None, help="a running Ray cluster's address (auto: the local one)")
    parser.add_argument("--out", type=Path, default=Path("runs/rllib"))
    args = parser.parse_args()

    torch.set_num_threads(args.learner_threads)
    ray.init(address=args.address)
    rows, algo = train(ppo_config(args.runners, args.envs_per_runner, args.route, args.seed), args.iterations)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out / "curve.json", rows)
    algo.save_to_path(str((args.out / "checkpoint").resolve()))
    print(f"wrote {args.out / 'curve.json'} and {args.out / 'checkpoint'}")
    ray.shutdown()


if __name__ == "__main__":
    main()
