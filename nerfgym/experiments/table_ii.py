"""``nerfgym table RUN [--yaw-split]``: Table II over seeds from a run's stage records, and where its yaw error
comes from.

Reads ``RUN/stages/driving_ROUTE_seedS.json`` (a ``nerfgym reproduce --only driving`` folder writes no report),
through :mod:`.records`, and with the yaw split the scene the routes were driven in (``RUN/scenes/aerial1``, else
the default town) for the routes' centre lines; prints markdown tables, writes nothing.

- Table II: every seed's rows aggregated as the report does (mean ± std, the paper's figure, marked only where
  every seed is on one side), and the paper's claims on Table II with their verdicts over the paired runs (the
  report's ``CLAIMS``).
- The yaw split (:func:`nerfgym.agents.deploy.yaw_breakdown`): from each driven path, the angle between the
  direction of travel (between consecutive poses) and the route's tangent at the nearest centre-line point, over
  every step (``all``: Table II's ``course_rmse_deg``, the same function of the same path),
  over the steps within ``IN_LANE`` of the centre line (``in lane``; :mod:`nerfgym.agents.deploy`, times the
  scale), and the share of steps outside it (``out``) and of the squared error they carry (``out share``): the
  in-lane driving against the excursions the safety driver ends. The expert's row is the floor a
  policy that imitates it can reach.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nerfgym.errors import ArtifactError
from nerfgym.experiments.records import driving_tables
from nerfgym.experiments.stages import driving_records
from nerfgym.experiments.tables import CLAIMS, PAPER_TABLE_II, TABLE_II_METRICS, aggregate, paired_verdict, versus

TRAJECTORY = {"loop": 1, "outer": 2, "zigzag": 3}  # the report's numbering of the paper's trajectories


def print_table(run: Path, yaw_split: bool = False, missing_ok: bool = False) -> bool:
    """Print Table II over the seeds of ``run``'s driving stages and the verdicts of the paper's claims on it; with
    ``yaw_split``, then the yaw split of every method's (and the expert's) driven paths. Returns whether it had
    any driving stage (without one: False with ``missing_ok``, else an error)."""
    runs = driving_tables(Path(run))
    if not runs:
        if missing_ok:
            return False
        raise ArtifactError(f"{run}: no driving stage records (stages/driving_ROUTE_seedS.json) nor localization "
                            "ones (stages/localizationK_seedS.json); expected the folder of a nerfgym reproduce run")
    print("| trajectory | method | position RMSE [m] | yaw RMSE [deg] | interventions |")
    print("|---|---|---|---|---|")
    for route in sorted(runs, key=lambda r: TRAJECTORY.get(r, 9)):
        k = TRAJECTORY.get(route)
        row = aggregate([runs[route][s] for s in sorted(runs[route])])
        for method, cell in row.items():
            paper = None if k is None else PAPER_TABLE_II.get(k, {}).get(method)
            figures = []
            for i, (metric, digits) in enumerate(zip(TABLE_II_METRICS, (2, 2, 1), strict=True)):
                text = f"{cell[metric]:.{digits}f} ± {cell['std'][metric]:.{digits}f}"
                figures.append(text if paper is None else f"{text} \\| {paper[i]}{versus(cell, metric, paper[i])}")
            print(f"| {k} ({route}) | {method} | " + " | ".join(figures) + " |")
    seeds = sorted({s for r in runs.values() for s in r})
    paired = {"runs": {s: {"table_ii": {route: runs[route][s] for route in runs if s in runs[route]}} for s in seeds}}
    print(f"\nseeds {seeds}; the paper's claims, over the paired runs (route and seed):")
    for claim in [c for c in CLAIMS if c.table == "table_ii"]:
        print(f"- {claim.text}: {paired_verdict(claim.pairs(paired))}")
    if yaw_split:
        print()
        print_yaw_split(Path(run))
    print(f"reproduce: nerfgym table {run}" + (" --yaw-split" if yaw_split else ""))
    return True


def print_yaw_split(run: Path) -> None:
    """Print the yaw split (the module's docstring) of every driven path in ``run``'s driving stages, mean ± sample
    std over the seeds per route and method."""
    from nerfgym.agents.deploy import IN_LANE, yaw_breakdown
    from nerfgym.envs.scene import load_scene
    from nerfgym.experiments.driving import route_arg
    from nerfgym.scene_folder import SCENE_FILE
    from nerfgym.town.routes import Route

    scene = run / "scenes" / "aerial1"
    road = load_scene(str(scene) if (scene / SCENE_FILE).exists() else None).road
    rows: dict[str, dict[str, list[dict]]] = {}
    records = driving_records(run)
    for tag, seeds in records.items():
        route = Route.build(road, route_arg(next(iter(seeds.values()))["config"]["route"]))
        for record in seeds.values():
            for method, path in record["result"]["paths"].items():
                split = yaw_breakdown(np.asarray(path), route)
                rows.setdefault(tag, {}).setdefault(method, []).append(split)
    print(f"| route | method | yaw RMSE, all [deg] | in lane (within {IN_LANE * route.scale:g} m) [deg] "
          "| steps out of lane | their share of the squared error |")
    print("|---|---|---|---|---|---|")
    for tag, methods in rows.items():
        for method, splits in methods.items():
            cells = []
            for key, digits in (("all", 2), ("in lane", 2), ("out", 3), ("out share", 2)):
                v = np.array([s[key] for s in splits])
                cells.append(f"{v.mean():.{digits}f} ± {v.std(ddof=1) if len(v) > 1 else 0.0:.{digits}f}")
            print(f"| {tag} | {method} | " + " | ".join(cells) + " |")
    print(f"\nseeds per route: {', '.join(f'{tag} {sorted(seeds)}' for tag, seeds in records.items())}")
