"""How much of a trained policy's yaw error is its frame-to-frame steering jitter, and what smoothing buys.

Deploys one saved policy of a ``nerfgym reproduce`` run (OUT/policies/seedS/ROUTE_METHOD.pt) along its route in
the reference town, as Table II does (the safety driver, the protocol's real car), and again with its steering
passed through an exponential moving average (``--smoothing``: the weight of the previous command), and on the
ideal car. Prints interventions, Table II's yaw RMSE (``course_rmse_deg``) and its in-lane part (as ``nerfgym table
--yaw-split``), and the RMS change of the commanded steering angle from one step to the next; ratios are against the
unsmoothed policy on the real car in the same run. ``--ablate`` adds the real car without each of its imperfections
in turn.

Run: python ablations/steering_jitter.py OUT/policies/seed0/loop_Ours+GV.pt [--smoothing 0.3 0.5]
"""

from __future__ import annotations

import argparse
from dataclasses import fields, replace
from pathlib import Path

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.bc import BCPolicy
from nerfgym.agents.deploy import deploy, yaw_breakdown
from nerfgym.envs.realcar import RealCar

COMMAND = "python ablations/steering_jitter.py"


class Smoothed:
    """``policy``'s steering through an exponential moving average with weight ``keep`` on the last command,
    restarted at every episode start (the safety driver's resets). Records every command it gives."""

    def __init__(self, policy, keep: float) -> None:
        self.policy, self.keep, self.last, self.commands = policy, keep, None, []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        action, _ = self.policy.predict(obs, deterministic=deterministic)
        if self.last is not None and not (episode_start is not None and bool(np.asarray(episode_start).any())):
            action = (self.keep * self.last + (1 - self.keep) * action).astype(np.float32)
        self.last = action
        self.commands.append(float(np.asarray(action).ravel()[0]))
        return action, None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", type=Path, help="a saved policy: OUT/policies/seedS/ROUTE_METHOD.pt")
    parser.add_argument("--route", default=None, help="the route it was trained on (default: from the file name)")
    parser.add_argument("--smoothing", type=float, nargs="*", default=[0.3, 0.5],
                        help="EMA weights on the previous command to try (0: none)")
    parser.add_argument("--scene", type=Path, default=None,
                        help="the town it drives in (default: OUT/scenes/aerial1 of the policy's run, as Table II)")
    parser.add_argument("--ablate", action="store_true", help="also the real car without each imperfection in turn")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    route = args.route or args.policy.stem.split("_")[0]
    scene = args.scene or args.policy.resolve().parents[2] / "scenes" / "aerial1"
    where = {"scene": str(scene)} if (scene / "scene.json").exists() else {}
    policy = BCPolicy.load(args.policy)
    env = gym.make("NerfCity-v0", route=route, **where).unwrapped
    line, max_steer = env.route, env.config.max_steer
    settings = [("real car", 0.0, RealCar())] + [(f"real car, EMA {k}", k, RealCar()) for k in args.smoothing if k]
    if args.ablate:
        settings += [(f"real car without {f.name}", 0.0, replace(RealCar(), **{f.name: 0.0})) for f in fields(RealCar)]
    settings.append(("ideal car", 0.0, RealCar.ideal()))
    print(f"{args.policy} on {route} in {where.get('scene', 'the default town')}, seed {args.seed}")
    print("| setting | interventions | yaw RMSE [deg] | in lane [deg] | commanded steering's change per step [deg] "
          "| yaw RMSE / the real car's |")
    print("|---|---|---|---|---|---|")
    base = None
    for name, keep, car in settings:
        driver = Smoothed(policy, keep)
        r = deploy(driver, route, "reference", seed=args.seed, **where, **car.options())
        yaw = yaw_breakdown(r["path"], line)
        jitter = float(np.degrees(max_steer * np.sqrt(np.mean(np.diff(driver.commands) ** 2))))
        base = base or r["course_rmse_deg"]
        print(f"| {name} | {r['interventions']} | {r['course_rmse_deg']:.2f} | {yaw['in lane']:.2f} | {jitter:.1f} "
              f"| {r['course_rmse_deg'] / base:.2f} |")
    print(f"reproduce: {COMMAND} {args.policy} --smoothing {' '.join(map(str, args.smoothing))}".rstrip()
          + f" --seed {args.seed}" + (" --ablate" if args.ablate else ""))


if __name__ == "__main__":
    main()
