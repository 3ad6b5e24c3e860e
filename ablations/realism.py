"""What the human-like demos and the real car do to Table II's methods: one change at a time, over seeds.

Three settings of the driving protocol, each run with every seed on the same fields (a ``nerfgym reproduce``
folder's scenes):
- ``before``: the protocol until now, every demo with 0.1 of injected steering noise, the ideal car;
- ``human demos``: Imit's demos wander as a person drives (``DrivingProtocol.wander``), no injected noise, the
  ideal car;
- ``human demos, real car``: the same, deployed on ``RealCar()`` (the protocol now).
The peer of each row is the row before it, in the same run. Printed: each method's interventions and position
RMSE, mean ± standard deviation over the seeds, per trajectory. The runs go side by side, one per core, each on
one thread, as in ``nerfgym reproduce`` (cached in OUT/realism/stages).

Run: python ablations/realism.py --run OUT [--quick | --full] [--seeds 2]
(OUT: a ``nerfgym reproduce --quick --out OUT`` folder, whose scenes/aerial1 and scenes/ground1 it drives.)
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

import numpy as np

from nerfgym.envs.realcar import RealCar
from nerfgym.experiments import Protocol
from nerfgym.experiments.driving import PAPER_METHODS, driving_experiment
from nerfgym.experiments.stages import Stages

COMMAND = "python ablations/realism.py"


def tag(setting: str) -> str:
    return setting.replace(" ", "_").replace(",", "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="a nerfgym reproduce folder (its scenes are driven)")
    parser.add_argument("--full", action="store_true", help="the full protocol's driving budgets (default: --quick)")
    parser.add_argument("--seeds", type=int, default=2)
    args = parser.parse_args()

    protocol = (Protocol.full() if args.full else Protocol.quick()).driving
    scene, gv = Path(args.run) / "scenes" / "aerial1", Path(args.run) / "scenes" / "ground1"
    settings = {"before": replace(protocol, noise=0.1, wander=0.0, car=RealCar.ideal()),
                "human demos": replace(protocol, car=RealCar.ideal()),
                "human demos, real car": protocol}
    jobs = [(f"{tag(name)}_{route}_seed{seed}", {"driving": asdict(p), "seed": seed, "route": route,
                                                  "scene": str(scene)},
             partial(driving_experiment, p, route, scene, gv, seed=seed))
            for name, p in settings.items() for route in protocol.routes for seed in range(args.seeds)]
    done = Stages(Path(args.run) / "realism", quiet=True).run_many(jobs)  # one process per core, cached in OUT
    print("| trajectory | setting | " + " | ".join(PAPER_METHODS) + " |")
    print("|---|---|" + "---|" * len(PAPER_METHODS))
    for t, route in enumerate(protocol.routes, 1):
        for name in settings:
            runs = [done[f"{tag(name)}_{route}_seed{seed}"]["table"] for seed in range(args.seeds)]
            cells = []
            for m in PAPER_METHODS:
                n = np.array([r[m]["interventions"] for r in runs], float)
                e = np.array([r[m]["position_rmse_m"] for r in runs])
                cells.append(f"{n.mean():.1f} ± {n.std(ddof=1) if len(n) > 1 else 0:.1f}, "
                             f"{e.mean():.3f} ± {e.std(ddof=1) if len(e) > 1 else 0:.3f} m")
            print(f"| {t} ({route}) | {name} | " + " | ".join(cells) + " |", flush=True)
    print("cells: interventions, position RMSE; mean ± standard deviation over seeds " + ", ".join(
        map(str, range(args.seeds))))
    print(f"reproduce: {COMMAND} --run {args.run}" + (" --full" if args.full else "") + f" --seeds {args.seeds}")


if __name__ == "__main__":
    main()
