"""How much of a Table II row's spread over seeds comes from one seed stream alone? Each job reruns the driving
stage of the chosen methods on one route with experiment run 0's data and seeds, except the stream ``--stream``
(default "training": the same demos and views, another network's initialisation and batches; "deploy": the same
network, another drive of the real car), which takes the seeds of runs 0 .. K-1
(``driving_experiment(streams=...)``).

A DAgger curve that moves by less than the training stream's spread over iterations measures the retraining, not
the drives (benchmarks/RESULTS.md, issue 41). On the scenes of a ``nerfgym reproduce`` folder (``--quick``, or the
full protocol's with ``--full``). Printed per route and method: course RMSE mean ± standard deviation, its range
and the interventions of each seed. The jobs go one per core, each on one thread, as in ``nerfgym reproduce``, and
are cached in OUT/seed_spread/stages.

Run: python ablations/seed_spread.py --run OUT [--full] [--seeds 6] [--stream training] [--routes loop]
     [--methods Ours+GV]
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

import numpy as np

from nerfgym.experiments import Protocol
from nerfgym.experiments.driving import DAGGER_METHODS, TABLE_II_METHODS, driving_experiment, route_tag
from nerfgym.experiments.seeds import EXPERIMENT_STREAMS, derive
from nerfgym.experiments.stages import Stages

COMMAND = "python ablations/seed_spread.py"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, type=Path, help="a nerfgym reproduce folder (scenes aerial1, ground1)")
    parser.add_argument("--full", action="store_true", help="the full protocol's budgets (default: --quick)")
    parser.add_argument("--seeds", type=int, default=6, help="seeds 0 .. N-1 of the stream")
    parser.add_argument("--stream", choices=EXPERIMENT_STREAMS, default="training")
    parser.add_argument("--routes", nargs="+", default=["loop"])
    parser.add_argument("--methods", nargs="+", choices=TABLE_II_METHODS, default=["Ours+GV"])
    parser.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    args = parser.parse_args()
    if args.seeds < 2:
        parser.error(f"--seeds: at least 2 expected (a spread), got {args.seeds}")
    p = (Protocol.full() if args.full else Protocol.quick()).driving
    if not set(args.methods) & set(DAGGER_METHODS):
        p = replace(p, dagger=replace(p.dagger, iterations=0))
    scenes, methods = args.run / "scenes", tuple(args.methods)
    jobs = {(route, k): (f"{args.stream}_{route_tag(route)}_seed{k}",
                         {"driving": asdict(p), "route": route, "methods": methods, "stream": args.stream, "seed": k,
                          "scenes": str(scenes)},
                         partial(driving_experiment, p, route, scenes / "aerial1", scenes / "ground1", methods=methods,
                                 seed=0, streams={args.stream: derive(k, args.stream)}))
            for route in args.routes for k in range(args.seeds)}
    done = Stages(args.run / "seed_spread", quiet=True).run_many(list(jobs.values()), workers=args.workers)
    print(f"| route | method | course RMSE [deg] | range | interventions, {args.stream} seeds 0-{args.seeds - 1} |")
    print("|---|---|---|---|---|")
    for route in args.routes:
        for method in methods:
            rows = [done[jobs[(route, k)][0]]["table"][method] for k in range(args.seeds)]
            course = np.array([r["course_rmse_deg"] for r in rows])
            print(f"| {route} | {method} | {course.mean():.2f} ± {course.std(ddof=1):.2f} | {course.min():.2f}-"
                  f"{course.max():.2f} | {', '.join(str(r['interventions']) for r in rows)} |")
    print(f"every other stream: run 0's; protocol: {'full' if args.full else 'quick'}")
    print(f"reproduce: {COMMAND} --run {args.run}" + (" --full" if args.full else "") + f" --seeds {args.seeds} "
          f"--stream {args.stream} --routes {' '.join(args.routes)} --methods {' '.join(methods)}")


if __name__ == "__main__":
    main()
