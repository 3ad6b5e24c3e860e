"""PPO training throughput with Ray RLlib's env runners, against SB3's PPO on the same env in the same run.

Both train PPO with rl-zoo3's hyperparameters (examples/hyperparams/ppo.py) and the paper's CNN on
NerfCity-v0 with the same number of cars (``--runners`` x ``--envs-per-runner``) and the same rollout per car:
RLlib samples with ``--runners`` env-runner processes, each stepping nerfgym's batched env, and learns in the
driver; SB3 steps one batched env (:class:`nerfgym.agents.sb3.NerfCityVecEnv`) and learns in the same process.
Measured: env steps per second of training (sampling and learning), after one warm-up iteration each. Both
learners run on one torch thread, as examples/rllib_ppo.py's does.

Run (in the rllib extra's virtual environment):
python benchmarks/bench_rllib.py [--runners 2] [--envs-per-runner 4] [--iterations 4]
"""

from __future__ import annotations

import argparse
import os
import runpy
import time
from pathlib import Path

COMMAND = "python benchmarks/bench_rllib.py"
ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = runpy.run_path(str(ROOT / "examples" / "rllib_ppo.py"))


def rllib_rate(runners: int, envs_per_runner: int, iterations: int, renderer: str) -> float:
    """Env steps/s of RLlib PPO training iterations, after a warm-up iteration."""
    import ray

    os.environ.setdefault("RAY_worker_niceness", "0")  # as the SB3 peer (Ray's default is 15)
    ray.init(num_cpus=max(2, runners), include_dashboard=False, log_to_driver=False)
    try:
        config = EXAMPLE["ppo_config"](runners, envs_per_runner, renderer=renderer)
        algo = config.build_algo()
        algo.train()
        t0 = time.perf_counter()
        rows, _ = EXAMPLE["train"](config, iterations, log=lambda line: None, algo=algo)
        rate = rows[-1]["env_steps"] / (time.perf_counter() - t0)
        algo.stop()
    finally:
        ray.shutdown()
    return rate


def sb3_rate(envs: int, iterations: int, renderer: str) -> float:
    """Env steps/s of SB3 PPO training on the batched env with the same rollout and hyperparameters."""
    from stable_baselines3 import PPO

    from nerfgym.agents.sb3 import NerfCityVecEnv, PaperCNN

    args = runpy.run_path(str(ROOT / "examples" / "train_ppo.py"))["HYPERPARAMS"]  # its PPO arguments
    model = PPO("CnnPolicy", NerfCityVecEnv(envs, renderer=renderer), seed=0,
                policy_kwargs={"features_extractor_class": PaperCNN}, **args)
    per_iteration = envs * int(args["n_steps"])
    model.learn(per_iteration)
    t0 = time.perf_counter()
    model.learn(per_iteration * iterations, reset_num_timesteps=False)
    return per_iteration * iterations / (time.perf_counter() - t0)


def main() -> None:
    import torch

    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runners", type=int, default=2)
    parser.add_argument("--envs-per-runner", type=int, default=4)
    parser.add_argument("--iterations", type=int, default=4, help="timed training iterations after one warm-up")
    parser.add_argument("--renderer", default="surface")
    args = parser.parse_args()
    envs = args.runners * args.envs_per_runner
    ours = rllib_rate(args.runners, args.envs_per_runner, args.iterations, args.renderer)
    peer = sb3_rate(envs, args.iterations, args.renderer)
    print(f"PPO training, {envs} cars, {args.renderer} renderer: RLlib with {args.runners} env runners "
          f"{ours:.0f} env steps/s, SB3 in one process {peer:.0f} env steps/s, ratio {ours / peer:.2f}")
    print(f"reproduce: {COMMAND} --runners {args.runners} --envs-per-runner {args.envs_per_runner} "
          f"--iterations {args.iterations} --renderer {args.renderer}")


if __name__ == "__main__":
    main()
