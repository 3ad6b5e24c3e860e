"""PPO (Stable-Baselines3) on NerfCity-v0 with the paper's CNN and the natively batched env.

Trains within a wall-clock budget, evaluates the deterministic policy on fixed starts every
``--eval-every`` steps, and compares it with a random policy on the same starts. Writes
``curve.json`` and ``learning_curve.png`` (mean evaluation return and training episode return
against environment steps) to ``--out``.

Run: python examples/train_ppo.py --minutes 20 --out runs/ppo
With traffic, the policy setting its speed too:
python examples/train_ppo.py --traffic 8 --control steer_speed --min-speed 0 --minutes 20 --out runs/ppo_traffic
(needs the rl extra: `pip install nerfgym[rl]`). The hyperparameters are rl-zoo3's file
examples/hyperparams/ppo.py, which rl-zoo3 also takes (see that file).
"""

from __future__ import annotations

import argparse
import json
import os
import runpy
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.sb3 import NerfCityVecEnv
from nerfgym.io import atomic_write_bytes
from nerfgym.plots import pyplot, save_figure

# PPO's arguments, from the rl-zoo3 file (the zoo's own keys left out)
ZOO = runpy.run_path(str(Path(__file__).parent / "hyperparams" / "ppo.py"))["hyperparams"]["NerfCity-v0"]
HYPERPARAMS = {k: v for k, v in ZOO.items() if k not in ("policy", "n_envs", "n_timesteps", "policy_kwargs")}


def evaluate(env, act, starts: int) -> float:
    """Mean return over ``starts`` episodes reset with seeds 0..starts-1 (the same starts for every policy)."""
    returns = []
    for k in range(starts):
        obs, _ = env.reset(seed=k)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(act(obs))
            total, done = total + r, term or trunc
        returns.append(total)
    return float(np.mean(returns))


class Curve(BaseCallback):
    """Evaluates every ``every`` steps, records training episode returns, and stops at the time budget."""

    def __init__(self, eval_env, every: int, starts: int, seconds: float) -> None:
        super().__init__()
        self.eval_env, self.every, self.starts, self.seconds = eval_env, every, starts, seconds
        self.evals: list[dict] = []
        self.episodes: list[dict] = []
        self.t0 = time.perf_counter()
        self.next_eval = 0

    def _evaluate(self) -> None:
        ret = evaluate(self.eval_env, lambda o: self.model.predict(o, deterministic=True)[0], self.starts)
        self.evals.append({"steps": self.num_timesteps, "minutes": (time.perf_counter() - self.t0) / 60,
                           "eval_return": ret})
        print(f"  {self.num_timesteps:7d} steps  {self.evals[-1]['minutes']:5.1f} min  eval return {ret:7.1f}",
              flush=True)

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:
                self.episodes.append({"steps": self.num_timesteps, "return": info["episode"]["r"]})
        if self.num_timesteps >= self.next_eval:
            self._evaluate()
            self.next_eval += self.every
        return time.perf_counter() - self.t0 < self.seconds


def plot(curve: dict, path: Path) -> None:
    fig, ax = pyplot().subplots(figsize=(6, 3.5), dpi=120)
    if curve["episodes"]:
        ep = np.array([[e["steps"], e["return"]] for e in curve["episodes"]])
        k = max(1, len(ep) // 30)
        smooth = np.convolve(ep[:, 1], np.ones(k) / k, mode="valid")
        ax.plot(ep[k - 1:, 0], smooth, color="0.6", label=f"training episodes (mean of {k})")
    ev = np.array([[e["steps"], e["eval_return"]] for e in curve["evals"]])
    ax.plot(ev[:, 0], ev[:, 1], "o-", color="C0", label="PPO, deterministic, fixed starts")
    ax.axhline(curve["random_return"], color="C3", ls="--", label="random policy, same starts")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    env = curve.get("env", {})
    extra = f", traffic={env['traffic']}, {env['control']}" if env.get("traffic") else ""
    ax.set_title(f"PPO on NerfCity-v0 ({curve['route']}{extra}), {curve['minutes']:.0f} min on {curve['cpus']} CPUs",
                 fontsize=9)
    ax.legend(fontsize=7)
    save_figure(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--route", default="loop")
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--minutes", type=float, default=20.0, help="wall-clock training budget")
    parser.add_argument("--timesteps", type=int, default=1_000_000, help="step budget (whichever ends first)")
    parser.add_argument("--eval-every", type=int, default=5000)
    parser.add_argument("--eval-starts", type=int, default=5)
    parser.add_argument("--traffic", type=int, default=0, help="other cars on the roads")
    parser.add_argument("--control", default="steer", choices=("steer", "steer_speed"))
    parser.add_argument("--min-speed", type=float, default=0.2, help="[m/s] at speed action -1 (steer_speed)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/ppo")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    options = {"route": args.route, "traffic": args.traffic, "control": args.control, "min_speed": args.min_speed}
    eval_env = gym.make("NerfCity-v0", **options)
    space = eval_env.action_space
    space.seed(args.seed)
    random_return = evaluate(eval_env, lambda o: space.sample(), args.eval_starts)
    print(f"random policy: mean return {random_return:.1f} over {args.eval_starts} fixed starts", flush=True)

    vec = NerfCityVecEnv(args.num_envs, seed=args.seed, **options)
    model = PPO(ZOO["policy"], vec, seed=args.seed, device="cpu", verbose=0, policy_kwargs=ZOO["policy_kwargs"],
                **HYPERPARAMS)
    cb = Curve(eval_env, args.eval_every, args.eval_starts, args.minutes * 60)
    model.learn(total_timesteps=args.timesteps, callback=cb)
    cb._evaluate()
    model.save(out / "ppo_nerfcity")

    curve = {"route": args.route, "env": options, "seed": args.seed, "num_envs": args.num_envs,
             "hyperparams": HYPERPARAMS,
             "minutes": (time.perf_counter() - cb.t0) / 60, "cpus": os.cpu_count(), "steps": model.num_timesteps,
             "random_return": random_return, "evals": cb.evals, "episodes": cb.episodes}
    atomic_write_bytes(out / "curve.json", json.dumps(curve, indent=1).encode())
    plot(curve, out / "learning_curve.png")
    best = max(e["eval_return"] for e in cb.evals)
    print(f"PPO: final eval return {cb.evals[-1]['eval_return']:.1f}, best {best:.1f}, random {random_return:.1f} "
          f"({model.num_timesteps} steps in {curve['minutes']:.1f} min); plot: {out / 'learning_curve.png'}")


if __name__ == "__main__":
    main()
