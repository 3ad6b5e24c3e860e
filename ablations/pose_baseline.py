"""Table I's Baseline (the pose network trained on reference-town views) against the paper's: what sets its error.

The paper's Baseline is 0.12-0.15 m off; ours was 0.45-0.46 m in the full protocol. The paper trained it on
"data collected from manually driving the ground robot around the environment", with as many images as poses
sampled along the trajectory: poses on and near the driven path. nerfgym's protocol drew them over every lane
of the town (``LocalizationProtocol.sampling="lanes"``). This trains the Baseline (reference-town views, the
protocol's network and schedule) under each variant below, one change at a time, and localizes every frame of
the expert's drive of ``--route`` in the reference town with each:

* ``--views`` poses over every lane (``drivable_poses``, sampling "lanes");
* the same number along the route (``route_poses``, with the same lateral and heading spread: sampling
  "route", the protocol's default since);
* 3x as many poses over every lane.

It prints each variant's position and yaw RMSE on the drive, its training time, the town's width and the
error relative to it.

Run: python ablations/pose_baseline.py [--views 4000 --epochs 100 --seed 0]  (the full protocol's)
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.bc import BCConfig
from nerfgym.agents.expert import rollout
from nerfgym.agents.posenet import train_pose
from nerfgym.agents.poses import drivable_poses, pose_rmse, route_poses
from nerfgym.envs.city import NerfCityEnv
from nerfgym.experiments.driving import route_arg
from nerfgym.town.routes import Route

COMMAND = "python ablations/pose_baseline.py"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--route", default="outer")
    parser.add_argument("--views", type=int, default=4000)
    parser.add_argument("--epochs", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    city = NerfCityEnv()
    road, bounds = city.scene.road, city.scene.bounds
    drive = rollout(gym.make("NerfCity-v0", route=route_arg(args.route), renderer="reference", start=0.0),
                    seed=args.seed)
    frames, truth = np.stack(drive.observations), drive.poses()
    width = bounds[2] - bounds[0]
    rng = np.random.default_rng(args.seed)
    lane = float(road.get_lane(Route.build(road, args.route).lanes[0]).width_at(0.0))
    variants = {
        "poses over every lane (sampling 'lanes')": (drivable_poses(road, args.views, rng), args.epochs),
        "poses along the route (sampling 'route')": (route_poses(Route.build(road, args.route), args.views, rng,
                                                                 lane), args.epochs),
        "3x the views over every lane": (drivable_poses(road, 3 * args.views, rng), args.epochs),
    }
    print(f"Baseline on the expert's drive of {args.route!r} in the reference town ({len(frames)} frames); "
          f"town {width:.1f} m wide; {args.views} views, {args.epochs} epochs unless said")
    print("| variant | views | epochs | position RMSE [m] | yaw RMSE [deg] | position / town width | train [s] |")
    print("|---|---|---|---|---|---|---|")
    for name, (poses, epochs) in variants.items():
        t0 = time.perf_counter()
        cfg = BCConfig(epochs=epochs, lr_final=1e-4, seed=args.seed)
        net, _ = train_pose(city.views(poses, "reference"), poses, bounds, cfg, progress=False)
        took = time.perf_counter() - t0
        r = pose_rmse(net.predict(frames), truth)
        print(f"| {name} | {len(poses)} | {epochs} | {r['position_rmse_m']:.3f} | {r['yaw_rmse_deg']:.1f} | "
              f"{r['position_rmse_m'] / width:.3f} | {took:.0f} |", flush=True)
    print(f"reproduce: {COMMAND} --route {args.route} --views {args.views} --epochs {args.epochs} --seed {args.seed}")


if __name__ == "__main__":
    main()
