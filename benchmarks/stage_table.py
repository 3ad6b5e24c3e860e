"""Table II over seeds from a ``nerfgym reproduce --only driving`` folder's stage records (which write no report).

Reads OUT/stages/driving_ROUTE_seedS.json, aggregates every seed's rows as the report does (mean ± std, the
paper's figure, marked only where every seed is on one side) and checks the paper's order of methods.

Run: python benchmarks/stage_table.py OUT
"""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfgym.experiments.report import PAPER_TABLE_II, aggregate, rank_check, versus
from nerfgym.experiments.stages import driving_records

COMMAND = "python benchmarks/stage_table.py"
TRAJECTORY = {"loop": 1, "outer": 2, "zigzag": 3}  # the report's numbering of the paper's trajectories


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="a nerfgym reproduce folder")
    args = parser.parse_args()
    runs = {route: {seed: r["result"]["table"] for seed, r in seeds.items()}
            for route, seeds in driving_records(args.out).items()}
    print("| trajectory | method | position RMSE [m] | yaw RMSE [deg] | interventions |")
    print("|---|---|---|---|---|")
    ranks = []
    for route in sorted(runs, key=lambda r: TRAJECTORY.get(r, 9)):
        k = TRAJECTORY.get(route)
        row = aggregate([runs[route][s] for s in sorted(runs[route])])
        for method, cell in row.items():
            paper = PAPER_TABLE_II.get(k, {}).get(method)
            figures = []
            for i, (metric, digits) in enumerate((("position_rmse_m", 2), ("yaw_rmse_deg", 2), ("interventions", 1))):
                text = f"{cell[metric]:.{digits}f} ± {cell['std'][metric]:.{digits}f}"
                figures.append(text if paper is None else f"{text} \\| {paper[i]}{versus(cell, metric, paper[i])}")
            print(f"| {k} ({route}) | {method} | " + " | ".join(figures) + " |")
        holds, order = rank_check(row)
        ranks.append(f"- {route}: {'holds' if holds else 'does not hold'} ({' < '.join(order)})")
    seeds = sorted({s for r in runs.values() for s in r})
    print(f"\nseeds {seeds}; the paper's order of methods (Ours+GV, then Imit+GV and Ours, then Imit):")
    print("\n".join(ranks))
    print(f"reproduce: {COMMAND} {args.out}")


if __name__ == "__main__":
    main()
