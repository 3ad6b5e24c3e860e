"""Which photometric augmentation should every Table II method train with? Each variant of
``DrivingProtocol.photometric`` reruns the driving stage of every method (the same data, network, budget and
deployment on the real car) on every route and seed, and is compared with no augmentation run by run.

On the scenes of a ``nerfgym reproduce`` folder (``--quick``, or the full protocol's; ``--only driving`` makes
one). Printed per variant and method: mean ± standard deviation of interventions, position and course RMSE over
routes and seeds, and the paired verdict (sign test, :func:`nerfgym.experiments.tables.paired_verdict`) of
"the variant's course RMSE is below no augmentation's". The jobs go one per core, each on one thread, as in
``nerfgym reproduce``, and are cached in OUT/photometric/stages.

Run: python ablations/photometric.py --run OUT [--full] [--seeds 3] [--routes loop outer zigzag] [--variants NAME ...]
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

import numpy as np

from nerfgym.agents.bc_config import Photometric
from nerfgym.experiments import Protocol
from nerfgym.experiments.driving import PAPER_METHODS, driving_experiment, route_tag
from nerfgym.experiments.stages import Stages
from nerfgym.experiments.tables import paired_verdict

COMMAND = "python ablations/photometric.py"
VARIANTS = {
    "none": Photometric(),
    "brightness 0.1": Photometric(brightness=0.1),
    "brightness 0.2": Photometric(brightness=0.2),
    "brightness 0.3": Photometric(brightness=0.3),
    "brightness 0.2, contrast 0.1, colour 0.05, noise 3": Photometric(brightness=0.2, contrast=0.1, colour=0.05,
                                                                      noise=3.0),
}
METRICS = (("interventions", 1), ("position_rmse_m", 3), ("course_rmse_deg", 2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, type=Path, help="a nerfgym reproduce folder (scenes aerial1, ground1)")
    parser.add_argument("--full", action="store_true", help="the full protocol's budgets (default: --quick)")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--routes", nargs="+", default=["loop", "outer", "zigzag"])
    parser.add_argument("--variants", nargs="+", help=f"names of {list(VARIANTS)} (default: every one)")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    args = parser.parse_args()
    unknown = set(args.variants or ()) - set(VARIANTS)
    if unknown:
        parser.error(f"--variants: unknown {sorted(unknown)}, expected some of {list(VARIANTS)}")
    chosen = ["none"] + [v for v in VARIANTS if v != "none" and (not args.variants or v in args.variants)]
    base = (Protocol.full() if args.full else Protocol.quick()).driving
    scenes = args.run / "scenes"
    jobs = {}
    for name in chosen:
        p = replace(base, photometric=VARIANTS[name])
        for route in args.routes:
            for seed in range(args.seeds):
                stage = "_".join(["".join(c if c.isalnum() else "-" for c in name), route_tag(route), f"seed{seed}"])
                jobs[(name, route, seed)] = (stage, {"driving": asdict(p), "route": route, "seed": seed,
                                                     "scenes": str(scenes)},
                                             partial(driving_experiment, p, route, scenes / "aerial1",
                                                     scenes / "ground1", seed=seed))
    done = Stages(args.run / "photometric", quiet=True).run_many(list(jobs.values()), workers=args.workers)
    rows = {key: done[job[0]]["table"] for key, job in jobs.items()}
    runs = [(route, seed) for route in args.routes for seed in range(args.seeds)]
    print("| variant | method | interventions | position RMSE [m] | course RMSE [deg] | course RMSE below none's |")
    print("|---|---|---|---|---|---|")
    for name in chosen:
        for method in PAPER_METHODS:
            cells = []
            for metric, digits in METRICS:
                v = np.array([rows[(name, *r)][method][metric] for r in runs], float)
                cells.append(f"{v.mean():.{digits}f} ± {v.std(ddof=1) if len(v) > 1 else 0:.{digits}f}")
            verdict = "" if name == "none" else paired_verdict(
                [rows[(name, *r)][method]["course_rmse_deg"] < rows[("none", *r)][method]["course_rmse_deg"]
                 for r in runs])
            print(f"| {name} | {method} | " + " | ".join(cells) + f" | {verdict} |")
    print(f"mean ± standard deviation over routes {args.routes} and seeds 0-{args.seeds - 1}; protocol: "
          f"{'full' if args.full else 'quick'}")
    print(f"reproduce: {COMMAND} --run {args.run}" + (" --full" if args.full else "") + f" --seeds {args.seeds} "
          f"--routes {' '.join(args.routes)}" + ("" if not args.variants else " --variants "
                                                 + " ".join(f"'{n}'" for n in args.variants)))


if __name__ == "__main__":
    main()
