"""``nerfgym compare RUN_A RUN_B [--stages]``: are two ``nerfgym reproduce`` runs the same measurement?

Reads two runs' ``results.json`` (every seed's Table I, Table II and sanity figures, and every field's quality
figures) or, with ``stages``, every number (driven paths included, times left out) of the stage records
``OUT/stages/*.json`` that both folders hold: two runs made by different invocations (``--only``, ``--seeds``)
share stages but not a report. Both through :mod:`.records`, so a run recorded before Table II's yaw metric was
named ``course_rmse_deg`` compares with one after. Prints the cells compared, how many differ and the largest
difference per metric (with where); writes nothing.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

from nerfgym.errors import ArtifactError
from nerfgym.experiments.records import load_results, stage_results

TIMING = "seconds"  # a path through a record with this part is how long a stage took, not a result


def leaves(tree, path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], float]]:
    """(path, number) of every numeric leaf of a JSON tree (bools are not numbers)."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from leaves(v, (*path, str(k)))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from leaves(v, (*path, str(i)))
    elif isinstance(tree, int | float) and not isinstance(tree, bool):
        yield path, float(tree)


def compared_trees(run_a: Path, run_b: Path, stages: bool) -> tuple[dict, dict, str]:
    """The two runs' trees to compare, and what they hold in words."""
    if stages:
        a, b = stage_results(run_a), stage_results(run_b)
        both = sorted(a.keys() & b.keys())
        return {k: a[k] for k in both}, {k: b[k] for k in both}, f"the {len(both)} stages both hold: {', '.join(both)}"
    a, b = load_results(run_a), load_results(run_b)
    if a.get("seeds") != b.get("seeds"):
        raise ArtifactError(f"{run_a} and {run_b}: the runs have different seeds, {a.get('seeds')} and "
                            f"{b.get('seeds')} (expected the same; compare the stages both hold with --stages)")
    keep = ("runs", "fields")
    return {k: a[k] for k in keep}, {k: b[k] for k in keep}, f"every seed {a['seeds']}'s tables, every field's figures"


def compare(run_a: Path, run_b: Path, stages: bool = False) -> int:
    """Compare two runs cell by cell (``run_a``, ``run_b``: folders holding results.json, or the files; with
    ``stages``, the folders' stage records both hold); prints the cells compared, how many differ and the largest
    difference per metric. Returns 1 if any cell differs, else 0. Raises :class:`ArtifactError` when the runs
    hold different seeds or cells."""
    a, b, what = compared_trees(Path(run_a), Path(run_b), stages)
    cells = {p: x for p, x in leaves(a) if TIMING not in p}
    other = {p: x for p, x in leaves(b) if TIMING not in p}
    if cells.keys() != other.keys():
        raise ArtifactError(f"{run_a} and {run_b}: the runs hold different cells, "
                            f"{sorted(cells.keys() ^ other.keys())[:5]} ... (expected the same layout)")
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
    print(f"reproduce: nerfgym compare {run_a} {run_b}" + (" --stages" if stages else ""))
    return 1 if differ else 0
