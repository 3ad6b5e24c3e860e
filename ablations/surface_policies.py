"""Policies trained on the surface bake against policies trained on the volumetric bake, deployed in the town.

Table II's "Ours" (the aerial field's expert demos plus perturbation views, behaviour cloning) at the quick
protocol's driving budget, once with the field's surface bake (``renderer="surface"``) and once with its
volumetric bake, on each route and seed, deployed in the reference town of the scene (the default town by
default). Prints each cell as mean +- standard deviation over the seeds, and writes every run's numbers to
``--out`` (JSON).

Run: python ablations/surface_policies.py [--seeds 0 1 2] [--routes loop outer zigzag] [--out FILE]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from nerfgym.envs.config import BAKES
from nerfgym.experiments import Protocol, driving_experiment
from nerfgym.io import atomic_write_json

COMMAND = "python ablations/surface_policies.py"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--routes", nargs="+", default=["loop", "outer", "zigzag"])
    parser.add_argument("--scene", default=None, help="scene folder with both bakes (default: the default town)")
    parser.add_argument("--out", default="surface_policies.json")
    args = parser.parse_args()

    runs: list[dict] = []
    t0 = time.perf_counter()
    for renderer in BAKES:
        for seed in args.seeds:
            for route in args.routes:
                p = replace(Protocol.quick().driving, routes=(route,), renderer=renderer, seed=seed)
                r = driving_experiment(p, route, scene=args.scene, methods=("Ours",))
                row = r["table"]["Ours"]
                runs.append({"renderer": renderer, "seed": seed, "route": route,
                             "interventions": row["interventions"], "position_rmse_m": row["position_rmse_m"],
                             "course_rmse_deg": row["course_rmse_deg"], "expert_interventions":
                             r["sanity"]["expert"]["interventions"]})
                print(f"{renderer:10s} seed {seed} {route:7s} interventions {row['interventions']:3d}  path RMSE "
                      f"{row['position_rmse_m']:.3f} m  yaw RMSE {row['course_rmse_deg']:5.1f} deg  "
                      f"({time.perf_counter() - t0:.0f} s)", flush=True)
    atomic_write_json(args.out, {"command": COMMAND, "seeds": args.seeds, "routes": args.routes, "runs": runs})

    print(f"\nOurs, quick driving budget, deployed in the reference town; mean +- std over seeds {args.seeds}")
    print("| route | bake | interventions | path RMSE [m] | yaw RMSE [deg] |")
    print("|---|---|---|---|---|")
    for route in args.routes:
        for renderer in BAKES:
            rows = [r for r in runs if r["route"] == route and r["renderer"] == renderer]

            def cell(key: str, fmt: str, rows=rows) -> str:
                v = np.array([r[key] for r in rows], float)
                return f"{v.mean():{fmt}} +- {v.std():{fmt}}"

            print(f"| {route} | {renderer} | {cell('interventions', '.1f')} | {cell('position_rmse_m', '.3f')} | "
                  f"{cell('course_rmse_deg', '.1f')} |")
    print(f"reproduce: {COMMAND} --seeds {' '.join(map(str, args.seeds))} --routes {' '.join(args.routes)}")


if __name__ == "__main__":
    main()
