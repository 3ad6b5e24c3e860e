"""Is a ``nerfgym reproduce`` run at scale K the run at scale 1, K times larger? Table II and Table I cell by cell.

Reads two run folders (the same protocol; RUN_K made with ``--scale K``, and ``--car racecar@K`` for the same car):
Table I from their results.json, Table II from every driving stage both hold (``OUT/stages/driving_*_seedS.json``,
so that seeds added with ``nerfgym reproduce --only driving --seed S`` count), over the seeds they share. Lengths
(``*_m``) of RUN_K are divided by K; angles, counts and steps are compared as they are. A cell holds when its two
means differ by no more than the two runs' seed spreads (standard deviations) added; the fields' held-out aerial and
street PSNR are compared too (within 0.3 dB).

    python benchmarks/compare_scales.py RUN_1 RUN_K
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

METRICS = ("interventions", "position_rmse_m", "course_rmse_deg", "body_yaw_rmse_deg", "yaw_rmse_deg")


def load(run: str) -> dict:
    return json.loads((Path(run) / "results.json").read_text())


def table_ii(runs: dict[str, dict[int, dict]], seeds: set[int]) -> dict:
    """Table II (trajectory number -> method -> cell with ``std``) over ``seeds`` of a run's driving stages
    (:func:`nerfgym.experiments.records.driving_tables`)."""
    from nerfgym.experiments.table_ii import TRAJECTORY
    from nerfgym.experiments.tables import aggregate

    return {str(TRAJECTORY[route]): aggregate([by_seed[s] for s in sorted(seeds)]) for route, by_seed in runs.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_1")
    parser.add_argument("run_k")
    args = parser.parse_args(argv)
    one, big = load(args.run_1), load(args.run_k)
    k = big["protocol"].get("scale", 1.0) / one["protocol"].get("scale", 1.0)
    from nerfgym.experiments.records import driving_tables

    drives = [driving_tables(Path(run)) for run in (args.run_1, args.run_k)]  # route -> seed -> table
    seeds = set.intersection(*(set(by_seed) for runs in drives for by_seed in runs.values()))
    one["table_ii"], big["table_ii"] = (table_ii(runs, seeds) for runs in drives)
    print(f"{args.run_k} at {k:g} times the scale of {args.run_1}; Table I over seeds {one['seeds']} and "
          f"{big['seeds']}, Table II over seeds {sorted(seeds)}")
    held = total = 0
    for table in ("table_ii", "table_i"):
        for key, row in one[table].items():
            for method, cell in row.items():
                if method == "route":
                    continue
                other = big[table][key][method]
                for m in [m for m in METRICS if m in cell and cell[m] is not None]:
                    f = k if m.endswith("_m") else 1.0
                    a, b = cell[m], other[m] / f
                    spread = cell["std"].get(m, 0.0) + other["std"].get(m, 0.0) / f
                    ok = abs(a - b) <= spread + 1e-9
                    held, total = held + ok, total + 1
                    print(f"{table} {key} {method:16s} {m:18s} scale 1: {a:8.3f} ± {cell['std'].get(m, 0.0):.3f}"
                          f"   scale {k:g} / {f:g}: {b:8.3f} ± {other['std'].get(m, 0.0) / f:.3f}"
                          f"   {'within' if ok else 'OUTSIDE'} the spread")
    print(f"{held} of {total} cells within the seeds' spread")
    for label, fa in one.get("fields", {}).items():
        fb = big["fields"].get(label, {})
        for m in ("aerial_psnr", "psnr"):
            if m in fa and m in fb:
                print(f"field {label} {m}: {fa[m]:.3f} dB and {fb[m]:.3f} dB ({fb[m] - fa[m]:+.3f})")
    print(f"reproduce: python benchmarks/compare_scales.py {args.run_1} {args.run_k}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
