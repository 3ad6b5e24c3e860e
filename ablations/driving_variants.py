"""Which variant of Table II's protocol should every method drive with? Each variant of ``DrivingProtocol`` (its
photometric augmentation, or the expert's lookahead) reruns the driving stage of every method (the same scenes,
network, budget and deployment on the real car) on every route and seed, and is compared with a reference
variant run by run.

On the scenes of a ``nerfgym reproduce`` folder (``--quick``, or the full protocol's; ``--only driving`` makes
one). Printed per variant and method: mean ± standard deviation of interventions, position and course RMSE over
routes and seeds, and the paired verdicts (sign test, :func:`nerfgym.experiments.tables.paired_verdict`) of
"the variant's course RMSE is below the reference's" and "it drives better than the reference"
(:func:`~nerfgym.experiments.tables.better_drive`, as the report's claims). The reference is ``--against``
(default: none, no photometric augmentation). ``--expert`` adds the expert's own row (its demos' driver, on the
same car): the floor of a method that imitates it. The jobs go one per core, each on one thread, as in
``nerfgym reproduce``, and are cached in OUT/driving_variants/stages.

Run: python ablations/driving_variants.py --run OUT [--full] [--seeds 3] [--routes loop outer zigzag]
     [--variants NAME ...] [--against NAME] [--expert]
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
from nerfgym.experiments.tables import better_drive, paired_verdict

COMMAND = "python ablations/driving_variants.py"
BRIGHT = Photometric(brightness=0.2)
VARIANTS: dict[str, dict] = {  # name -> the DrivingProtocol fields it sets
    "none": {"photometric": Photometric()},
    "brightness 0.1": {"photometric": Photometric(brightness=0.1)},
    "brightness 0.2": {"photometric": BRIGHT},
    "brightness 0.3": {"photometric": Photometric(brightness=0.3)},
    "brightness 0.2, contrast 0.1": {"photometric": replace(BRIGHT, contrast=0.1)},
    "brightness 0.2, colour 0.05": {"photometric": replace(BRIGHT, colour=0.05)},
    "brightness 0.2, noise 3": {"photometric": replace(BRIGHT, noise=3.0)},
    "brightness 0.2, contrast 0.1, colour 0.05, noise 3": {
        "photometric": replace(BRIGHT, contrast=0.1, colour=0.05, noise=3.0)},
    "brightness 0.2, lookahead 0.3": {"photometric": BRIGHT, "lookahead": 0.3},
}
METRICS = (("interventions", 1), ("position_rmse_m", 3), ("course_rmse_deg", 2))


def mean_std(values: list[float], digits: int) -> str:
    v = np.asarray(values, float)
    return f"{v.mean():.{digits}f} ± {v.std(ddof=1) if len(v) > 1 else 0:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, type=Path, help="a nerfgym reproduce folder (scenes aerial1, ground1)")
    parser.add_argument("--full", action="store_true", help="the full protocol's budgets (default: --quick)")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--routes", nargs="+", default=["loop", "outer", "zigzag"])
    parser.add_argument("--variants", nargs="+", help=f"names of {list(VARIANTS)} (default: every one)")
    parser.add_argument("--against", default="none", help="the reference variant of the verdicts (default: none)")
    parser.add_argument("--expert", action="store_true", help="add the expert's row of each variant")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    args = parser.parse_args()
    unknown = (set(args.variants or ()) | {args.against}) - set(VARIANTS)
    if unknown:
        parser.error(f"--variants, --against: unknown {sorted(unknown)}, expected some of {list(VARIANTS)}")
    ref = args.against
    chosen = [ref, *(v for v in VARIANTS if v != ref and (not args.variants or v in args.variants))]
    base = (Protocol.full() if args.full else Protocol.quick()).driving
    scenes = args.run / "scenes"
    jobs = {}
    for name in chosen:
        p = replace(base, **VARIANTS[name])
        for route in args.routes:
            for seed in range(args.seeds):
                stage = "_".join(["".join(c if c.isalnum() else "-" for c in name), route_tag(route), f"seed{seed}"])
                jobs[(name, route, seed)] = (
                    stage, {"driving": asdict(p), "route": route, "seed": seed, "scenes": str(scenes)},
                    partial(driving_experiment, p, route, scenes / "aerial1", scenes / "ground1", seed=seed))
    done = Stages(args.run / "driving_variants", quiet=True).run_many(list(jobs.values()), workers=args.workers)
    results = {key: done[job[0]] for key, job in jobs.items()}
    runs = [(route, seed) for route in args.routes for seed in range(args.seeds)]
    print(f"| variant | method | interventions | position RMSE [m] | course RMSE [deg] | course RMSE below {ref}'s "
          f"| drives better than {ref} |")
    print("|---|---|---|---|---|---|---|")
    for name in chosen:
        for method in PAPER_METHODS:
            rows = [(results[(name, *r)]["table"][method], results[(ref, *r)]["table"][method]) for r in runs]
            cells = [mean_std([a[metric] for a, _ in rows], digits) for metric, digits in METRICS]
            verdicts = ["", ""] if name == ref else [
                paired_verdict([a["course_rmse_deg"] < b["course_rmse_deg"] for a, b in rows]),
                paired_verdict([better_drive(a, b) for a, b in rows])]
            print(f"| {name} | {method} | " + " | ".join(cells + verdicts) + " |")
        if args.expert:
            sanity = [results[(name, *r)]["sanity"]["expert"] for r in runs]
            cells = [mean_std([e[metric] for e in sanity], digits) for metric, digits in METRICS]
            print(f"| {name} | expert | " + " | ".join(cells) + " | | |")
    print(f"mean ± standard deviation over routes {args.routes} and seeds 0-{args.seeds - 1}; protocol: "
          f"{'full' if args.full else 'quick'}")
    print(f"reproduce: {COMMAND} --run {args.run}" + (" --full" if args.full else "") + f" --seeds {args.seeds} "
          f"--routes {' '.join(args.routes)}"
          + ("" if not args.variants else " --variants " + " ".join(f"'{n}'" for n in args.variants))
          + ("" if ref == "none" else f" --against '{ref}'") + (" --expert" if args.expert else ""))


if __name__ == "__main__":
    main()
