"""Table I's fused rows again, with today's EKF, from the estimates a ``nerfgym reproduce`` run saved: does the
filter cost a good network its accuracy, and is it ever worse than the odometry with a bad one?

Each Table I stage (OUT/stages/localizationS_seedR.json) keeps every network's estimates along the test drive, the
true path and the network's held-out noise floor; the IMU's readings are drawn again from the run's seed (the
stream "imu"), so this reruns :func:`nerfgym.experiments.localization.fused_track` exactly as the stage did, in
seconds, with no network trained. Printed per method over every scenario and run: the network's RMSE, the fused
RMSE of the stage (the code it ran on) and of today's code, mean and worst, how often the fused track is worse
than the network alone and than the odometry alone, and the estimates used.

With ``--levers GLOB``, the stages of ``ablations/pose_levers.py`` named so in OUT/pose_levers/stages instead (e.g.
``'baseline_100_epochs_*'``).

Run: python ablations/ekf_rows.py --run OUT [--levers GLOB] [--methods Baseline Ours Oracle Ours+self]
"""

from __future__ import annotations

import argparse
import shlex
from fnmatch import fnmatch
from pathlib import Path

import numpy as np

from nerfgym.agents.imu import ImuConfig, dead_reckoning, simulate_imu
from nerfgym.agents.poses import pose_rmse
from nerfgym.cars import car_profile
from nerfgym.envs.config import CityConfig
from nerfgym.experiments.localization import fused_track
from nerfgym.experiments.seeds import experiment_seeds
from nerfgym.experiments.stages import stage_records

COMMAND = "python ablations/ekf_rows.py"
RMSE = ("position_rmse_m", "yaw_rmse_deg")


def rerun(record: dict, method: str, world: dict) -> dict[str, np.ndarray]:
    """(position [m], yaw [deg]) RMSE of ``method``'s network alone, of the stage's fused track, of today's fused
    track and of the odometry alone, and today's estimates used, on one Table I stage ``record`` of a run whose
    towns' ``scale`` and ``car`` are ``world``'s (a pose_levers record names neither)."""
    config, result = {**world, **record["config"]}, record["result"]
    truth, estimates = np.array(result["paths"]["truth"]), np.array(result["paths"][method])
    dt, scale = CityConfig().dt, config["scale"]
    wheelbase = car_profile(config["car"], scale).wheelbase
    imu = ImuConfig(seed=experiment_seeds(config["seed"])["imu"], scale=scale, wheelbase=wheelbase)
    rate, speed = simulate_imu(truth, dt, imu)
    fused, stats = fused_track(estimates, np.array(result["ekf"][method]["meas_std_floor"]), truth[0], rate, speed,
                               dt, imu)
    rows = {"network": pose_rmse(estimates, truth), "stage": result["table"][f"{method}+IMU"],
            "today": pose_rmse(fused, truth),
            "odometry": pose_rmse(dead_reckoning(truth[0], rate, speed, dt, wheelbase), truth)}
    return {k: np.array([v[m] for m in RMSE]) for k, v in rows.items()} | {"used": np.array(stats["used"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, type=Path, help="a nerfgym reproduce folder")
    parser.add_argument("--levers", metavar="GLOB", help="ablations/pose_levers.py's stages of these names instead")
    parser.add_argument("--methods", nargs="+", default=["Baseline", "Ours", "Oracle", "Ours+self"])
    args = parser.parse_args()
    records = (stage_records(args.run, "localization") if args.levers is None else
               {n: r for n, r in stage_records(args.run / "pose_levers").items() if fnmatch(n, args.levers)})
    if not records:
        where = "stages/localizationS_seedR.json" if args.levers is None else f"pose_levers/stages/{args.levers}.json"
        raise SystemExit(f"{args.run}: no Table I stage ({where}) found")
    towns = stage_records(args.run, "town")
    if not towns:
        raise SystemExit(f"{args.run}/stages: no town stage (townS.json) found, for the towns' scale and car")
    world = {k: next(iter(towns.values()))["config"][k] for k in ("scale", "car")}
    print("| method | network [m / deg] | fused, stage's code | fused, today's | worst today | today worse than "
          "network (pos / yaw) | worse than odometry (pos / yaw) | used |")
    print("|---|---|---|---|---|---|---|---|")
    for method in args.methods:
        runs = [rerun(r, method, world) for r in records.values() if method in r["result"]["paths"]]
        if not runs:
            continue
        got = {k: np.array([r[k] for r in runs]) for k in runs[0]}
        worse = (got["today"] > got["network"]).sum(0)
        worse_odo = (got["today"] > got["odometry"] + 1e-9).sum(0)
        m = {k: v.mean(0) for k, v in got.items()}
        print(f"| {method} | {m['network'][0]:.3f} / {m['network'][1]:.2f} | {m['stage'][0]:.3f} / "
              f"{m['stage'][1]:.2f} | {m['today'][0]:.3f} / {m['today'][1]:.2f} | {got['today'][:, 0].max():.3f} / "
              f"{got['today'][:, 1].max():.2f} | {worse[0]} / {worse[1]} of {len(runs)} | {worse_odo[0]} / "
              f"{worse_odo[1]} | {m['used']:.0f} |")
    print(f"odometry alone: {m['odometry'][0]:.3f} m / {m['odometry'][1]:.2f} deg (mean)")
    print(f"reproduce: {COMMAND} --run {args.run}" + ("" if args.levers is None else f" --levers '{args.levers}'")
          + f" --methods {shlex.join(args.methods)}")


if __name__ == "__main__":
    main()
