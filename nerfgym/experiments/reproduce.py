"""``nerfgym reproduce``: the paper's two tables in the reference town, end to end, in one command.

Stages, each cached in ``OUT/stages/NAME.json`` with the key it was computed for (see :mod:`.stages`):

1. ``town{k}``: build and capture scenario k (aerial and ground images) into ``OUT/towns/s{k}``.
2. ``field{k}``: fit a field to scenario k's aerial images, bake it into ``OUT/scenes/aerial{k}``;
   ``field1_noprior`` is the same without the road prior (for the figure), ``gv1`` a field fitted
   to scenario 1's ground images (the GV baselines), baked into ``OUT/scenes/ground1``.
3. ``driving_{route}_seed{s}`` (Table II, scenario 1): :func:`.driving.driving_experiment` per route.
4. ``localization{k}_seed{s}`` (Table I): :func:`.localization.localization_experiment` per scenario.
   Stages 3 and 4 run once per experiment seed s (``Protocol.seeds`` of them, from ``driving.seed``).
5. The report: ``report.md`` (each cell's mean and spread over the seeds), figures, a GIF and ``results.json``
   with every number: ``table_i`` and ``table_ii`` the means (with ``std`` and ``runs``), ``runs`` each seed's
   tables (:mod:`.report`).

``only`` reruns one kind of stage ("town", "field", "driving" or "localization") even if it is cached
(fields are fitted afresh), runs what it needs as usual (cached stages are read), and skips the rest and
the report.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

from nerfgym.errors import ConfigError
from nerfgym.experiments import report
from nerfgym.experiments.driving import driving_experiment, route_tag
from nerfgym.experiments.localization import localization_experiment
from nerfgym.experiments.protocol import Protocol
from nerfgym.experiments.stages import Stages
from nerfgym.experiments.world import fit_and_bake, make_town
from nerfgym.io import atomic_write_bytes

ONLY = ("town", "field", "driving", "localization")
RESULTS_FORMAT, RESULTS_VERSION = "nerfgym.reproduce_results", 3  # 3: seeds, runs, tables of means


def reproduce(out: str | Path, protocol: Protocol, quiet: bool = False, command: str = "",
              aerial: str | Path | None = None, roads: str | Path | None = None, only: str | None = None,
              workers: int | None = None) -> dict:
    """Run every stage of ``protocol`` into folder ``out``; returns results.json's content (with ``only``:
    ``{"stages": {name: result}}`` of the stages it ran, and no report).

    With ``aerial`` (a folder or file: a user's aerial ``transforms.json``) the same protocol runs on
    that capture instead of the generated scenarios: one field (the road network ``roads``, by default
    ``road_network.json`` beside the dataset), the driving protocol's routes as the trajectories. Where
    no reference town sits beside the dataset (``scene.json``), there is no ground truth to deploy in:
    the field-trained methods are driven in the field and those that need the reference town or its
    ground images (Imit, Imit+GV, Ours+GV, Baseline) are left out.

    The experiments (every seed's driving and localization stages) run in ``workers`` processes (default: one
    per core), each on one thread, so that a seed's numbers do not depend on the machine's core count.
    """
    if only is not None and only not in ONLY:
        raise ConfigError(f"reproduce: only={only!r}, expected one of {ONLY}")
    out = Path(out)
    stages = Stages(out, quiet)
    p = protocol.to_dict()
    t_start = time.perf_counter()
    fit, capture = protocol.fit, protocol.capture
    noprior = replace(fit, road_prior=False)
    gv_scene: Path | None = None
    noprior_scene: Path | None = None
    world = {"seed": protocol.seed, "capture": p["capture"], "fit": p["fit"]}
    refit = only == "field"
    fields: dict[str, dict] = {}  # the aerial fields' stage results, for the report's street table
    if aerial is None:
        scenarios = list(protocol.scenarios)
        towns = {k: out / "towns" / f"s{k}" for k in scenarios}
        scenes = {k: out / "scenes" / f"aerial{k}" for k in scenarios}
        for k in scenarios:
            stages.run(f"town{k}", {"scenario": k, "seed": protocol.seed, "capture": p["capture"]},
                       partial(make_town, towns[k], k, protocol.seed, capture, quiet), rerun=only == "town")
        if only == "town":
            return {"stages": stages.ran}
        for k in scenarios:
            fields[f"aerial{k}"] = stages.run(
                f"field{k}", world, partial(fit_and_bake, towns[k] / "aerial", out / "fields" / f"aerial{k}", scenes[k],
                                            fit, quiet, fresh=refit), rerun=refit)
        first = scenarios[0]
        gv_scene = out / "scenes" / f"ground{first}"
        noprior_scene = out / "scenes" / f"aerial{first}_noprior"
        if only != "localization":  # the GV methods' field
            stages.run(f"gv{first}", world, partial(fit_and_bake, towns[first] / "ground",
                                                    out / "fields" / f"ground{first}", gv_scene, fit, quiet,
                                                    fresh=refit), rerun=refit)
        if only in (None, "field"):  # the report's street views
            fields[f"aerial{first}_noprior"] = stages.run(
                f"field{first}_noprior", {**world, "fit": noprior.to_dict()},
                partial(fit_and_bake, towns[first] / "aerial", out / "fields" / f"aerial{first}_noprior", noprior_scene,
                        noprior, quiet, fresh=refit), rerun=refit)
        source: dict[str, Any] = {"scenarios": scenarios}
    else:
        dataset = Path(aerial)
        dataset = dataset.parent if dataset.name == "transforms.json" else dataset
        first, scenarios = 1, [1]
        scenes = {1: out / "scenes" / "own"}
        source = {"aerial": str(dataset.resolve()), "roads": str(Path(roads).resolve()) if roads else None}
        fields["own"] = stages.run("field_own", {"fit": p["fit"], **source},
                   partial(fit_and_bake, dataset, out / "fields" / "own", scenes[1], fit, quiet, roads, refit),
                   rerun=refit)
    real = "reference" if (scenes[first] / "scene.json").exists() else "field"
    if only == "field":
        return {"stages": stages.ran}

    base = {**world, **source}
    seeds = protocol.experiment_seeds()
    # the experiments, once per seed, on the shared towns and fields: (seed, table, row, stage job)
    jobs: list[tuple[int, str, Any, tuple]] = []
    for seed in seeds:
        ps = protocol.with_seeds(experiments=seed)
        pd = ps.to_dict()
        drive_key = {k: v for k, v in pd["driving"].items() if k != "routes"}  # each route is a stage of its own
        if only in (None, "driving"):
            jobs += [(seed, "driving", route, (f"driving_{route_tag(route)}_seed{seed}",
                                               {**base, "driving": drive_key, "route": route},
                                               partial(driving_experiment, ps.driving, route, scenes[first], gv_scene,
                                                       real, policies=out / "policies" / f"seed{seed}")))
                     for route in ps.driving.routes]
        if only in (None, "localization"):
            jobs += [(seed, "localization", k, (f"localization{k}_seed{seed}",
                                                {**base, "localization": pd["localization"], "scenario": k},
                                                partial(localization_experiment, ps.localization, scenes[k], real,
                                                        networks=out / "policies" / f"seed{seed}")))
                     for k in scenarios]
    done = stages.run_many([job for *_, job in jobs], rerun=only is not None, workers=workers)
    runs: dict[int, dict] = {seed: {"driving": {}, "localization": {}} for seed in seeds}
    for seed, table, row, (name, *_) in jobs:
        runs[seed][table][row] = done[name]
    if only is not None:
        return {"stages": stages.ran}

    routes = protocol.driving.routes
    per_seed = {str(seed): {"table_i": {str(k): v["table"] for k, v in r["localization"].items()},
                            "table_ii": {str(t): {"route": route, **r["driving"][route]["table"]}
                                         for t, route in enumerate(routes, 1)},
                            "sanity": {route: r["driving"][route]["sanity"] for route in routes}}
                for seed, r in runs.items()}
    results: dict[str, Any] = {
        "format": RESULTS_FORMAT, "format_version": RESULTS_VERSION, "command": command, "protocol": p,
        "source": source, "deployed_in": real, "seeds": seeds, "world_seed": protocol.seed,
        "versions": report.versions(),
        "table_i": report.aggregate([r["table_i"] for r in per_seed.values()]),
        "table_ii": report.aggregate([r["table_ii"] for r in per_seed.values()]),
        "sanity": report.aggregate([r["sanity"] for r in per_seed.values()]),
        "runs": per_seed,
        "fields": {name: {"aerial_psnr": r["metrics"]["aerial_holdout"]["psnr"], **r["metrics"].get("street", {})}
                   for name, r in fields.items()},
        "stage_seconds": dict(stages.seconds), "wall_seconds": time.perf_counter() - t_start}
    driving = runs[seeds[0]]["driving"]  # the figures show the first seed's drives
    report.trajectories_figure(out / "trajectories.png", scenes[first], driving, routes)
    results["street_views"] = noprior_scene is not None and real == "reference"
    if noprior_scene is not None and real == "reference":
        report.street_views(out / "street_views.png", scenes[first], noprior_scene, routes[0])
    best = report.best_drive(per_seed[str(seeds[0])]["table_ii"])
    report.drive_gif(out / "best_method.gif", scenes[first], driving[best[1]]["paths"][best[2]], best[1], real)
    results["best"] = {"trajectory": best[0], "route": best[1], "method": best[2], "seed": seeds[0]}
    atomic_write_bytes(out / "results.json", json.dumps(results, indent=1).encode())
    atomic_write_bytes(out / "report.md", report.report_markdown(results).encode())
    stages.log(f"report: {out / 'report.md'}")
    return results

