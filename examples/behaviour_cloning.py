"""Behaviour cloning from field views only, then driving in the reference town ("the real world").

Per route, as in the paper: expert demos driven in the baked field (with a little steering noise),
plus perturbation views (Algorithm 2: off-path poses labelled with recovery steering), train the
paper's 5-conv network (L1, Adam 1e-2) ("Ours"); the same with the demos alone ("Ours-demos"); then
each policy drives the route from its start in the reference town with a safety driver, who puts the
car back on the route whenever it strays: interventions and path RMSE per route. This is the driving
experiment of ``nerfgym reproduce`` (:func:`nerfgym.experiments.driving_experiment`) on the default town.

Run: python examples/behaviour_cloning.py --views 2000 --epochs 20
"""

from __future__ import annotations

import argparse
import time

from nerfgym.agents.augment import AugmentConfig
from nerfgym.experiments import DrivingProtocol, driving_experiment
from nerfgym.town.routes import NAMED_ROUTES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--views", type=int, default=2000, help="perturbed views per route")
    parser.add_argument("--lateral-std", type=float, default=AugmentConfig.lateral_std, help="[m]")
    parser.add_argument("--heading-std", type=float, default=AugmentConfig.heading_std, help="[rad]")
    parser.add_argument("--wrong-side", type=float, default=AugmentConfig.wrong_side, help="share in the oncoming lane")
    parser.add_argument("--demos", type=int, default=3, help="expert episodes per route")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--routes", nargs="+", default=sorted(NAMED_ROUTES),
                        help='named routes, or intersections separated by spaces ("0,0 1,0")')
    args = parser.parse_args()
    augment = AugmentConfig(views=args.views, lateral_std=args.lateral_std, heading_std=args.heading_std,
                            wrong_side=args.wrong_side)
    protocol = DrivingProtocol(demos=args.demos, augment=augment, epochs=args.epochs)

    for route in args.routes:
        t0 = time.perf_counter()
        result = driving_experiment(protocol, route, methods=("Ours-demos", "Ours"), seed=args.seed)
        for method, r in result["table"].items():
            print(f"{route:7s} {method:10s} {r['samples']:5d} images -> reference town: {r['interventions']:2d} "
                  f"interventions, path RMSE {r['position_rmse_m']:.3f} m {r['course_rmse_deg']:.1f} deg", flush=True)
        print(f"  ({time.perf_counter() - t0:.0f} s; expert {result['sanity']['expert']['interventions']}, random "
              f"{result['sanity']['random']['interventions']} interventions)")


if __name__ == "__main__":
    main()
