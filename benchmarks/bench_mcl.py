"""The map-based localizer (``nerfgym.agents.mcl``) in the reference town: accuracy, convergence, kidnapping, rate.

The expert drives ``--route`` in the reference town (the car camera sees the town); the simulated IMU gives
the yaw rate and the wheel speed. ``MapLocalizer`` starts with no pose and localizes every frame on the
field of the same scene (its surface bake), once per descriptor metric. Reported: the time to converge
(the first frame from which the position error stays under 0.3 m), the position and yaw RMSE after it, the
kidnapped car (halfway, the car is put down a quarter of the drive back, unannounced: the time until the
error is back under 0.3 m for good) and the frames per second of the filter on this machine. The peer is
odometry alone from the true start (dead reckoning), in the same run. Its speed's peer is Table I's pose network
(Ours, Ours+self: the same network), one frame at a time as on the car, in the same run.

Run: python benchmarks/bench_mcl.py [--route outer] [--scene SCENE] [--seed 0] [--set FIELD=VALUE ...]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.expert import rollout
from nerfgym.agents.imu import ImuConfig, dead_reckoning, simulate_imu
from nerfgym.agents.mcl import MapLocalizer, MCLConfig, converged_from, localize_drive
from nerfgym.agents.posenet import train_pose
from nerfgym.agents.poses import pose_rmse
from nerfgym.envs.city import NerfCityEnv
from nerfgym.experiments.protocol import LocalizationProtocol

COMMAND = "python benchmarks/bench_mcl.py"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--route", default="outer")
    parser.add_argument("--scene", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="an MCLConfig field to change, e.g. --set temperature=0.1 (repeatable)")
    parser.add_argument("--metrics", default="gradient,colour", help="descriptor metrics to compare")
    args = parser.parse_args()
    options = {k: _value(getattr(MCLConfig, k), v) for k, v in (s.split("=", 1) for s in args.set)}

    city = NerfCityEnv(scene=args.scene)
    drive = rollout(gym.make("NerfCity-v0", scene=args.scene, route=args.route, renderer="reference", start=0.0),
                    seed=args.seed)
    frames, truth, dt = np.stack(drive.observations), drive.poses(), city.config.dt
    rate, speed = simulate_imu(truth, dt, ImuConfig(seed=args.seed))
    print(f"{len(frames)} frames ({len(frames) * dt:.0f} s) of the expert on {args.route!r} in the reference town, "
          f"{os.cpu_count()} cores")
    odo = pose_rmse(dead_reckoning(truth[0], rate, speed, dt, city.config.wheelbase), truth)
    print(f"peer, odometry alone from the true start: {odo['position_rmse_m']:.3f} m, {odo['yaw_rmse_deg']:.1f} deg")
    print("| metric | converged after [s] | position RMSE after [m] | yaw RMSE after [deg] | frames/s |")
    print("|---|---|---|---|---|")
    rates = {}
    for metric in args.metrics.split(","):
        loc = MapLocalizer(city, MCLConfig(**{**options, "metric": metric, "seed": args.seed}))
        t0 = time.perf_counter()
        est, _ = localize_drive(loc, frames, rate, speed, dt)
        fps = rates[metric] = len(frames) / (time.perf_counter() - t0)
        err = np.linalg.norm(est[:, :2] - truth[:, :2], axis=1)
        k = converged_from(err, loc.config.locked)
        after = pose_rmse(est[k:], truth[k:]) if k is not None else {"position_rmse_m": np.nan, "yaw_rmse_deg": np.nan}
        when = "never" if k is None else f"{k * dt:.1f}"
        print(f"| {metric} | {when} | {after['position_rmse_m']:.3f} | {after['yaw_rmse_deg']:.1f} | {fps:.1f} |",
              flush=True)

    # Table I's pose network, trained for one epoch on the drive itself: its speed, not its accuracy
    training = replace(LocalizationProtocol().training(args.seed), epochs=1)
    net, _ = train_pose(frames, truth, city.scene.bounds, training, progress=False)
    t0 = time.perf_counter()
    for frame in frames:
        net.predict(frame)
    net_fps = len(frames) / (time.perf_counter() - t0)
    print(f"Table I's pose network, one frame at a time: {net_fps:.1f} frames/s, "
          + ", ".join(f"{net_fps / r:.0f}x the map-based localizer ({m})" for m, r in rates.items()))

    # the kidnapped car: halfway, it is put down a quarter of the drive back and drives on from there; the
    # odometry goes on as the car feels it, saying nothing of the jump
    half, j0 = len(frames) // 2, len(frames) // 4
    second = np.arange(j0, j0 + len(frames) - half)
    k_frames, k_truth = np.concatenate([frames[:half], frames[second]]), np.concatenate([truth[:half], truth[second]])
    k_rate = np.concatenate([rate[:half], rate[second[:-1]]])
    k_speed = np.concatenate([speed[:half], speed[second[:-1]]])
    loc = MapLocalizer(city, MCLConfig(**{**options, "seed": args.seed}))
    est, _ = localize_drive(loc, k_frames, k_rate, k_speed, dt)
    err = np.linalg.norm(est[:, :2] - k_truth[:, :2], axis=1)
    k = converged_from(err[half:], loc.config.locked)
    moved = np.linalg.norm(truth[half - 1, :2] - truth[j0, :2])
    print(f"kidnapped at {half * dt:.1f} s (put down {moved:.1f} m away): "
          + ("not recovered" if k is None else f"recovered after {k * dt:.1f} s"))
    print(f"reproduce: {COMMAND} --route {args.route} --seed {args.seed} --metrics {args.metrics}"
          + (f" --scene {args.scene}" if args.scene else "") + "".join(f" --set {s}" for s in args.set))


def _value(default, text: str):
    """``text`` as the type of an MCLConfig field's ``default``."""
    return text.lower() in ("1", "true", "yes") if isinstance(default, bool) else type(default)(text)


if __name__ == "__main__":
    main()
