"""Are two ``nerfgym reproduce`` runs the same measurement? Compares every seed's Table I, Table II and sanity
figures, and every field's quality figures, of two results.json files, cell by cell.

Prints the number of cells compared, how many differ, and the largest difference per metric (with where).
Exits 1 if any cell differs. With ``--stages``, compares instead every number (driven paths included, times
left out) of the stage records (OUT/stages/*.json) that both folders hold: two runs made by different
invocations (``--only``, ``--seeds``) share stages but not a report.

Run: python benchmarks/compare_reports.py RUN_A RUN_B [--stages]   (folders holding results.json, or the files)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from nerfgym.experiments.stages import stage_records

COMMAND = "python benchmarks/compare_reports.py"


def leaves(tree, path=()):
    """(path, number) of every numeric leaf of a JSON tree."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from leaves(v, (*path, str(k)))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from leaves(v, (*path, str(i)))
    elif isinstance(tree, int | float) and not isinstance(tree, bool):
        yield path, float(tree)


def load(path: Path) -> dict:
    path = path / "results.json" if path.is_dir() else path
    return json.loads(path.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--stages", action="store_true", help="compare the stage records both folders hold")
    args = parser.parse_args()
    if args.stages:
        a, b = ({name: r["result"] for name, r in stage_records(folder).items()} for folder in (args.a, args.b))
        a, b = {k: a[k] for k in a.keys() & b.keys()}, {k: b[k] for k in a.keys() & b.keys()}
        what = f"the {len(a)} stages both hold: {', '.join(sorted(a))}"
    else:
        a, b = load(args.a), load(args.b)
        if a.get("seeds") != b.get("seeds"):
            sys.exit(f"the runs have different seeds: {a.get('seeds')} and {b.get('seeds')}")
        what = f"every seed {a['seeds']}'s tables, every field's figures"
        a, b = {k: a[k] for k in ("runs", "fields")}, {k: b[k] for k in ("runs", "fields")}
    timing = "seconds"  # how long a stage took is not a result
    cells = {p: x for p, x in leaves(a) if timing not in p}
    other = {p: x for p, x in leaves(b) if timing not in p}
    if cells.keys() != other.keys():
        sys.exit(f"the runs hold different cells: {sorted(cells.keys() ^ other.keys())[:5]} ...")
    worst: dict[str, tuple[float, str]] = {}
    differ = 0
    for path, x in cells.items():
        y = other[path]
        same = x == y or (math.isnan(x) and math.isnan(y))
        d = 0.0 if same else math.inf if math.isnan(x) or math.isnan(y) else abs(x - y)
        differ += not same
        metric = path[-1]
        if d > worst.get(metric, (0.0, ""))[0]:
            worst[metric] = (d, "/".join(path[:-1]))
    print(f"{len(cells)} cells ({what}): {differ} differ")
    for metric, (d, where) in sorted(worst.items()):
        print(f"  {metric}: largest difference {d:.6g} ({where})")
    print(f"reproduce: {COMMAND} {args.a} {args.b}" + (" --stages" if args.stages else ""))
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
