"""The expert's floor: how well the pure-pursuit expert itself drives the real car in the reference town.

The expert labels every method's data, so its course error is the imitators' ceiling. For each route and seed it
drives with the protocol's real car (``RealCar.for_car``: latency, steering trim and jitter, speed error) and a
safety driver, as Table II deploys: the old expert (pure pursuit from where the car is) and the anticipating one
(``ExpertConfig.anticipating()``: from where the car will be when its command lands, at half the lookahead).
Prints one JSON row per expert and route (course RMSE [deg], position RMSE [m], interventions: mean and standard
deviation over the seeds) and writes them to ``--out`` as JSON. ``--lookahead-ratios`` drives both experts at
each of those lookaheads (times the env's) instead of their own; ``--ideal-car`` drives the simulator's car.

Run: python examples/expert_floor.py --seeds 3 [--routes loop outer zigzag] [--out runs/expert_floor.json]
     python examples/expert_floor.py --seeds 1 --routes loop --lookahead-ratios 0.375 0.5 1.0 [--ideal-car]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from nerfgym.agents.deploy import deploy
from nerfgym.agents.expert import EXPERTS
from nerfgym.envs.realcar import RealCar
from nerfgym.experiments.driving import route_arg
from nerfgym.io import write_artifact


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--routes", nargs="+", default=["loop", "outer", "zigzag"],
                        help='named routes, or intersections separated by spaces ("0,0 1,0")')
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 .. N-1 of the real car's errors")
    parser.add_argument("--car", default="racecar", help="the real car's profile (RealCar.for_car)")
    parser.add_argument("--ideal-car", action="store_true", help="the simulator's perfect car instead")
    parser.add_argument("--lookahead-ratios", type=float, nargs="+",
                        help="drive both experts at each of these lookaheads (times the env's)")
    parser.add_argument("--out", type=Path, help="write the rows here (JSON)")
    args = parser.parse_args()
    car = RealCar.ideal() if args.ideal_car else RealCar.for_car(args.car)
    experts = [(name, e if ratio is None else replace(e, lookahead_ratio=ratio)) for ratio in
               (args.lookahead_ratios or [None]) for name, e in EXPERTS.items()]
    rows = []
    for name, expert in experts:
        for route in args.routes:
            runs = [deploy(None, route_arg(route), "reference", seed=s, expert=expert, **car.options())
                    for s in range(args.seeds)]
            row = {"expert": name, "lookahead_ratio": expert.lookahead_ratio, "route": route, "seeds": args.seeds}
            for key in ("course_rmse_deg", "position_rmse_m", "interventions"):
                values = np.array([r[key] for r in runs], dtype=np.float64)
                row[key], row[key + "_std"] = round(float(values.mean()), 4), round(float(values.std()), 4)
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.out:
        write_artifact(args.out, "nerfgym.expert_floor", 1, {**vars(args), "out": str(args.out)}, {"rows": rows})
    print(f"reproduce: python examples/expert_floor.py --seeds {args.seeds} --routes {' '.join(args.routes)}"
          + (f" --lookahead-ratios {' '.join(map(str, args.lookahead_ratios))}" if args.lookahead_ratios else "")
          + (" --ideal-car" if args.ideal_car else ""))


if __name__ == "__main__":
    main()
