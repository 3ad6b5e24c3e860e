"""What each lever does to Ours, the pose network trained on field views, under Table I's protocol: one lever at a
time, then together, over seeds. With ``--method Ours+self``, to Ours+self (Ours' field views and unlabeled drives
labelled by the map-based localizer) instead, with its own levers; with ``--method Baseline`` or ``Oracle``, to
that row (Oracle: Ours' network and poses on the reference town's renders).

Each lever is a change of ``LocalizationProtocol`` (the quick protocol's by default), applied to the scenes of a
``nerfgym reproduce`` folder (``--scenarios``, default the first), with the map-based row off (on for
Ours+self, whose labels it makes). Ours trains on
field views over every lane and is tested on the expert's drive of the route in the reference town through the
real car's camera; Ours+IMU is the same network fused with the IMU in the EKF. The peer of every row is the
first, ``protocol``, in the same run. Printed: position and yaw RMSE of Ours and Ours+IMU, the EKF's fused
estimates, mean ± standard deviation over the seeds, and Ours' error on held-out field views (where it was
trained: the gap between it and the town's is the field's); with ``--baseline``, Baseline's with the same
lever. The jobs go side by side, one per core, each on one thread, as in ``nerfgym reproduce`` (cached in
OUT/pose_levers/stages).

Run: python ablations/pose_levers.py --run OUT [--full] [--seeds 2] [--scenarios 1] [--levers NAME ...] [--baseline]
     [--method Ours+self|Baseline|Oracle]
(OUT: a ``nerfgym reproduce --quick --out OUT`` folder, or one of ``--only field``.)
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

import numpy as np

from nerfgym.agents.bc_config import Photometric
from nerfgym.envs.realcar import RealCar
from nerfgym.experiments import Protocol
from nerfgym.experiments.localization import ORACLE_ROW, SELF_ROW, localization_experiment
from nerfgym.experiments.stages import Stages

COMMAND = "python ablations/pose_levers.py"
PHOTOMETRIC = {"photometric": Photometric(brightness=0.3, contrast=0.2, colour=0.1, noise=4.0)}


def levers(views: int, method: str = "Ours") -> dict[str, dict]:
    """Lever name -> the LocalizationProtocol fields it changes, for ``method``."""
    if method == SELF_ROW:  # the protocol's row: self_views drives' frames, field views along the route
        return {
            "protocol": {},
            f"half the drives' frames ({views // 2})": {"self_views": views // 2},
            f"as many drives' frames as views ({views})": {"self_views": views},
            f"twice the drives' frames ({2 * views})": {"self_views": 2 * views},
            "field views over every lane": {"self_sampling": "lanes"},
            "100 epochs": {"epochs": 100},
            "filters 32": {"filters": 32},
        }
    return {
        "protocol": {},
        "route sampling (easier)": {"sampling": "route"},
        "ideal car (clean test views)": {"car": RealCar.ideal()},
        "volumetric bake": {"renderer": "volumetric"},
        "standardize": {"standardize": True},
        "downsample 4": {"downsample": 4},
        "brightness 0.3": {"photometric": Photometric(brightness=0.3)},
        "photometric": PHOTOMETRIC,
        "camera jitter (2 cm, 2 deg, 2 deg)": {"camera_jitter": (0.02, 2.0, 2.0)},
        "camera jitter (4 cm, 4 deg, 4 deg)": {"camera_jitter": (0.04, 4.0, 4.0)},
        f"views x4 ({4 * views})": {"views": 4 * views},
        "standardize + downsample 4": {"standardize": True, "downsample": 4},
        "standardize + photometric": {"standardize": True, **PHOTOMETRIC},
        "all but views": {"standardize": True, "downsample": 4, **PHOTOMETRIC},
        "all": {"standardize": True, "downsample": 4, **PHOTOMETRIC, "views": 4 * views},
        **{f"filters {n}": {"filters": n} for n in (16, 32, 64)},  # a larger encoder than the paper's 8
        "100 epochs": {"epochs": 100},  # the full protocol's training at the quick one's views
    }


def tag(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="a nerfgym reproduce folder (its scenes are localized in)")
    parser.add_argument("--full", action="store_true", help="the full protocol's budgets (default: --quick)")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--scenarios", type=int, nargs="+", default=[1])
    parser.add_argument("--levers", nargs="+", help="lever names (default: every one)")
    parser.add_argument("--baseline", action="store_true", help="train and test Baseline too, with the same lever")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    parser.add_argument("--method", choices=("Ours", SELF_ROW, "Baseline", ORACLE_ROW), default="Ours",
                        help="the row the levers act on")
    args = parser.parse_args()
    if args.baseline and args.method == "Baseline":
        parser.error("--baseline: Baseline is --method already")

    base = (Protocol.full() if args.full else Protocol.quick()).localization
    base = base if args.method == SELF_ROW else replace(base, particles=0)  # Ours+self's labels need the localizer
    chosen = levers(base.views, args.method)
    unknown = set(args.levers or ()) - set(chosen)
    if unknown:
        parser.error(f"--levers: unknown {sorted(unknown)}, expected some of {list(chosen)}")
    chosen = {k: v for k, v in chosen.items() if not args.levers or k in args.levers}
    run = Path(args.run)
    ours = args.method
    methods = ("Baseline", ours) if args.baseline else (ours,)
    prefix = {"Ours": "", SELF_ROW: "self_", "Baseline": "baseline_", ORACLE_ROW: "oracle_"}[ours]  # stage names
    jobs = {}
    first: dict = {}  # protocol -> the first lever that makes it: levers that change nothing share its stages
    for name, change in chosen.items():
        p = replace(base, **change)
        lever = first.setdefault(p, name)
        for k in args.scenarios:
            scene = run / "scenes" / f"aerial{k}"
            for seed in range(args.seeds):
                stage = prefix + f"{tag(lever)}_s{k}_seed{seed}" + ("_baseline" if args.baseline else "")
                jobs[(name, k, seed)] = (stage,
                                         {"localization": asdict(p), "seed": seed, "scene": str(scene),
                                          "methods": methods},
                                         partial(localization_experiment, p, scene, methods=methods, seed=seed))
    unique = list({job[0]: job for job in jobs.values()}.values())
    done = Stages(run / "pose_levers", quiet=True).run_many(unique, workers=args.workers)
    print(f"| lever | {ours} position [m] | {ours} yaw [deg] | {ours}+IMU position [m] | {ours}+IMU yaw [deg] | "
          f"estimates fused | {ours} on held-out views of its own kind, x / y [m] |"
          + (" Baseline position [m] |" * args.baseline) + (" its labels' RMSE [m] |" * (ours == SELF_ROW)))
    print("|---|---|---|---|---|---|---|" + "---|" * (args.baseline + (ours == SELF_ROW)))
    for name in chosen:
        rows = [done[job[0]]["table"] for (n, _, _), job in jobs.items() if n == name]

        def cell(method: str, metric: str, digits: int, rows=rows) -> str:
            v = np.array([r[method][metric] for r in rows], float)
            return f"{v.mean():.{digits}f} ± {v.std(ddof=1) if len(v) > 1 else 0:.{digits}f}"

        floor = np.array([done[job[0]]["ekf"][ours]["meas_std_floor"][:2] for (n, _, _), job in jobs.items()
                          if n == name])
        print(f"| {name} | {cell(ours, 'position_rmse_m', 2)} | {cell(ours, 'yaw_rmse_deg', 1)} | "
              f"{cell(ours + '+IMU', 'position_rmse_m', 2)} | {cell(ours + '+IMU', 'yaw_rmse_deg', 1)} | "
              f"{cell(ours + '+IMU', 'estimates_used', 0)} | {floor[:, 0].mean():.2f} / {floor[:, 1].mean():.2f} |"
              + (f" {cell('Baseline', 'position_rmse_m', 2)} |" if args.baseline else "")
              + (f" {cell(ours, 'self_label_rmse_m', 3)} |" if ours == SELF_ROW else ""), flush=True)
    print(f"mean ± standard deviation over seeds 0-{args.seeds - 1} and scenarios {args.scenarios}; protocol: "
          f"{'full' if args.full else 'quick'} ({base.views} views, {base.epochs} epochs)")
    print(f"reproduce: {COMMAND} --run {args.run}" + (" --full" if args.full else "") + f" --seeds {args.seeds} "
          f"--scenarios {' '.join(map(str, args.scenarios))}" + (" --baseline" if args.baseline else "")
          + (f" --method {ours}" if ours != "Ours" else "")
          + ("" if not args.levers else " --levers " + " ".join(f"'{n}'" for n in args.levers)))


if __name__ == "__main__":
    main()
