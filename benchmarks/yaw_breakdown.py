"""Where Table II's yaw error comes from: in the lane, or in the excursions the safety driver ends.

Reads OUT/stages/driving_ROUTE_seedS.json (the driven paths of every method and of the expert) and measures,
from each path, the angle between the direction of travel (between consecutive poses) and the route's tangent
at the nearest centre-line point:

- ``all``: over every step (close to the report's yaw RMSE, which takes the slip angle from the steering);
- ``in lane``: over the steps within ``--lane`` of the centre line (half the safety driver's limit);
- ``out``: the share of steps outside it, and ``out share``, their share of the squared error.

The expert's row is the floor a policy that imitates it can reach. Mean ± sample std over the seeds.

Run: python benchmarks/yaw_breakdown.py OUT [--scene OUT/scenes/aerial1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.deploy import yaw_breakdown
from nerfgym.experiments.driving import route_arg
from nerfgym.experiments.stages import driving_records

COMMAND = "python benchmarks/yaw_breakdown.py"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="a nerfgym reproduce folder")
    parser.add_argument("--scene", type=Path, default=None,
                        help="the scene the routes were driven in (default: OUT/scenes/aerial1, else the default town)")
    parser.add_argument("--lane", type=float, default=0.1, help="[m] the in-lane band around the centre line")
    args = parser.parse_args()
    scene = args.scene or (args.out / "scenes" / "aerial1")
    scene_arg = str(scene) if (scene / "scene.json").exists() else None
    rows: dict[str, dict[str, list[dict]]] = {}
    records = driving_records(args.out)
    for tag, seeds in records.items():
        spec = next(iter(seeds.values()))["config"]["route"]
        route = gym.make("NerfCity-v0", scene=scene_arg, route=route_arg(spec)).unwrapped.route
        for record in seeds.values():
            for method, path in record["result"]["paths"].items():
                split = yaw_breakdown(np.asarray(path), route, args.lane)
                rows.setdefault(tag, {}).setdefault(method, []).append(split)
    print(f"| route | method | yaw RMSE, all [deg] | in lane (within {args.lane} m) [deg] | steps out of lane "
          "| their share of the squared error |")
    print("|---|---|---|---|---|---|")
    for tag, methods in rows.items():
        for method, runs in methods.items():
            cells = []
            for key, digits in (("all", 2), ("in lane", 2), ("out", 3), ("out share", 2)):
                v = np.array([r[key] for r in runs])
                cells.append(f"{v.mean():.{digits}f} ± {v.std(ddof=1) if len(v) > 1 else 0.0:.{digits}f}")
            print(f"| {tag} | {method} | " + " | ".join(cells) + " |")
    print(f"\nseeds per route: {', '.join(f'{tag} {sorted(seeds)}' for tag, seeds in records.items())}")
    print(f"reproduce: {COMMAND} {args.out}" + (f" --scene {args.scene}" if args.scene else ""))


if __name__ == "__main__":
    main()
