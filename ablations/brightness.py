"""Does brightness augmentation in training make a method robust to the real car's auto-exposure?

On the towns and fields of a finished ``nerfgym reproduce`` run (full protocol, or ``--quick``), reruns one
method's driving stage (:func:`nerfgym.experiments.driving_experiment`: the same data, network, budget and
deployment on the real car) with ``BCConfig.brightness`` set, and sets it beside the run's own stage record of
the same route and seed, made by the same code without it (stages reproduce bit for bit:
``nerfgym compare A B --stages``). Prints interventions, position and yaw RMSE per route and seed, then the mean
over the seeds and the ratio of the yaw RMSEs.

Run: python ablations/brightness.py OUT [--quick] [--method Ours+GV] [--brightness 0.2] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from nerfgym.experiments.driving import driving_experiment, route_tag
from nerfgym.experiments.protocol import Protocol
from nerfgym.experiments.records import driving_row
from nerfgym.experiments.stages import one_thread

COMMAND = "python ablations/brightness.py"
METRICS = ("interventions", "position_rmse_m", "course_rmse_deg")


def rerun(out: Path, quick: bool, route: str, seed: int, method: str, brightness: float) -> dict:
    """``method``'s Table II row on ``route`` with ``seed``, trained with brightness augmentation."""
    p = (Protocol.quick() if quick else Protocol.full()).driving
    r = driving_experiment(p, route, out / "scenes" / "aerial1", out / "scenes" / "ground1", methods=(method,),
                           bc={"brightness": brightness}, seed=seed)
    return r["table"][method]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="a finished nerfgym reproduce folder (its scenes and stage records)")
    parser.add_argument("--quick", action="store_true", help="the run was made with --quick")
    parser.add_argument("--method", default="Ours+GV")
    parser.add_argument("--brightness", type=float, default=0.2, help="std of the log gain drawn per image")
    parser.add_argument("--routes", nargs="+", default=["loop", "outer", "zigzag"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    protocol = (Protocol.quick() if args.quick else Protocol.full()).to_dict()
    recorded = json.loads((args.out / "results.json").read_text())["protocol"]
    if {k: v for k, v in recorded.items() if k != "seeds"} != {k: v for k, v in protocol.items() if k != "seeds"}:
        raise SystemExit(f"{args.out}: its protocol is not the {'quick' if args.quick else 'full'} one")
    jobs = [(route, seed) for route in args.routes for seed in args.seeds]
    # reproduce's workers: one torch and one numba thread each, so the numbers do not depend on how many run at once
    with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=one_thread) as pool:
        rows = list(pool.map(rerun, *zip(*[(args.out, args.quick, r, s, args.method, args.brightness)
                                           for r, s in jobs], strict=True)))
    print(f"{args.method}, the run's stage record (without) and retrained with brightness {args.brightness} (with):")
    print("| route | seed | interventions without / with | position RMSE [m] | yaw RMSE [deg] |")
    print("|---|---|---|---|---|")
    pairs = {}
    for (route, seed), new in zip(jobs, rows, strict=True):
        stage = args.out / "stages" / f"driving_{route_tag(route)}_seed{seed}.json"
        old = driving_row(json.loads(stage.read_text())["result"]["table"][args.method])
        pairs.setdefault(route, []).append((old, new))
        print(f"| {route} | {seed} | " + " | ".join(f"{old[m]:.3g} / {new[m]:.3g}" for m in METRICS) + " |")
    print("\nmean over the seeds, without / with (yaw ratio with / without):")
    for route, runs in pairs.items():
        mean = {m: (np.mean([o[m] for o, _ in runs]), np.mean([n[m] for _, n in runs])) for m in METRICS}
        print(f"- {route}: " + ", ".join(f"{m} {a:.3g} / {b:.3g}" for m, (a, b) in mean.items())
              + f" (yaw ratio {mean['course_rmse_deg'][1] / mean['course_rmse_deg'][0]:.2f})")
    print(f"reproduce: {COMMAND} {args.out}{' --quick' if args.quick else ''} --method {args.method} "
          f"--brightness {args.brightness} --routes {' '.join(args.routes)} --seeds {' '.join(map(str, args.seeds))}")


if __name__ == "__main__":
    main()
