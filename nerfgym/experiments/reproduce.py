"""``nerfgym reproduce``: the paper's two tables in the reference town, end to end, in one command.

Stages, each cached in ``OUT/stages/NAME.json`` with the key it was computed for (see :mod:`.stages`):

1. ``town{k}``: build and capture scenario k (aerial and ground images) into ``OUT/towns/s{k}``.
2. ``field{k}``: fit a field to scenario k's aerial images, bake it into ``OUT/scenes/aerial{k}``;
   ``field1_noprior`` is the same without the road prior (for the figure), ``gv1`` a field fitted
   to scenario 1's ground images (the GV baselines), baked into ``OUT/scenes/ground1``.
3. ``driving_{route}_seed{s}`` (Table II, scenario 1): :func:`.driving.driving_experiment` per route.
4. ``localization{k}_seed{s}`` (Table I): :func:`.localization.localization_experiment` per scenario.
   Stages 3 and 4 run once per experiment seed s (``Protocol.seeds`` of them, from ``Protocol.seed``).
5. The report: ``report.md`` (each cell's mean and spread over the seeds), figures, a GIF and ``results.json``
   with every number: ``table_i`` and ``table_ii`` the means (with ``std`` and ``runs``), ``runs`` each seed's
   tables (:mod:`.tables`, :mod:`.figures`, :mod:`.markdown`).

``only`` runs one kind of stage ("town", "field", "driving" or "localization") and what it needs, and skips
the rest and the report; cached stages are read, so a killed run resumes. With ``rerun`` that kind's stages run
even if cached (fields are fitted afresh), for instance after a change of code: a stage's key is its protocol
fields, not the code.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

from nerfgym.errors import ConfigError
from nerfgym.experiments import figures
from nerfgym.experiments.driving import DAGGER_METHODS, driving_experiment, route_tag
from nerfgym.experiments.localization import localization_experiment
from nerfgym.experiments.markdown import report_markdown
from nerfgym.experiments.protocol import Protocol
from nerfgym.experiments.records import versions
from nerfgym.experiments.seeds import derive
from nerfgym.experiments.stages import Stages
from nerfgym.experiments.tables import aggregate, best_drive
from nerfgym.experiments.world import fit_and_bake, make_town
from nerfgym.io import atomic_write_bytes
from nerfgym.scene_folder import ROADS_FILE, SCENE_FILE

ONLY = ("town", "field", "driving", "localization")
RESULTS_FORMAT, RESULTS_VERSION = "nerfgym.reproduce_results", 3  # 3: seeds, runs, tables of means


@dataclass(frozen=True)
class Job:
    """One stage: its name (``OUT/stages/NAME.json``), the key it is cached under and what computes it."""

    name: str
    key: dict
    fn: Callable[[], dict]
    rerun: bool = False
    """Run even if cached (``only`` names its kind, and ``rerun`` is set). A world stage's; the experiments run
    side by side, forced or not together (:meth:`Stages.run_many`'s ``rerun``)."""


@dataclass
class Plan:
    """What a run does, decided before anything runs: the world's stages (run one after another, each fit on
    every core), then the experiments' (run side by side), then the report."""

    world: list[Job]
    experiments: list[tuple[int, str, Any, Job]]
    """(seed, "driving" or "localization", route or scenario, the stage)."""
    scenes: dict[int, Path]
    """Each scenario's aerial scene folder; the first is Table II's."""
    gv_scene: Path | None
    noprior_scene: Path | None
    fields: dict[str, str]
    """The report's field label -> the name of the stage that fits it."""
    real: str
    """Where the policies are judged: "reference" (a reference town is there) or "surface" (the field's bake)."""
    source: dict

    @property
    def first(self) -> int:
        return next(iter(self.scenes))


def plan(out: Path, protocol: Protocol, quiet: bool = False, aerial: str | Path | None = None,
         roads: str | Path | None = None, only: str | None = None, rerun: bool = False) -> Plan:
    """The stages :func:`reproduce` runs for these arguments (see its docstring), in order."""
    if only is not None and only not in ONLY:
        raise ConfigError(f"reproduce: only={only!r}, expected one of {ONLY}")
    if rerun and only is None:
        raise ConfigError("reproduce: rerun=True needs only= (the kind of stage to rerun), e.g. --only driving --rerun")
    p, fit, refit = protocol.to_dict(), protocol.fit, rerun and only == "field"
    fit_seed = derive(protocol.world_seed, "fit")
    world_key = {"world_seed": protocol.world_seed, "scale": protocol.scale, "car": protocol.car,
                 "capture": p["capture"], "fit": p["fit"]}

    def fit_job(name: str, dataset: Path, label: str, scene: Path, config=fit, key=world_key, roads=None) -> Job:
        return Job(name, key, partial(fit_and_bake, dataset, out / "fields" / label, scene, config, fit_seed, quiet,
                                      roads, refit), rerun=refit)

    world: list[Job] = []
    if aerial is None:
        scenarios = list(protocol.scenarios)
        towns = {k: out / "towns" / f"s{k}" for k in scenarios}
        scenes = {k: out / "scenes" / f"aerial{k}" for k in scenarios}
        world += [Job(f"town{k}", {"scenario": k, "world_seed": protocol.world_seed, "capture": p["capture"],
                                   "scale": protocol.scale, "car": protocol.car},
                      partial(make_town, towns[k], k, protocol.world_seed, protocol.capture, protocol.scale,
                              protocol.car, quiet),
                      rerun=rerun and only == "town") for k in scenarios]
        first = scenarios[0]
        gv_scene = out / "scenes" / f"ground{first}"
        noprior_scene = out / "scenes" / f"aerial{first}_noprior"
        fields = {f"aerial{k}": f"field{k}" for k in scenarios}
        if only != "town":
            world += [fit_job(f"field{k}", towns[k] / "aerial", f"aerial{k}", scenes[k]) for k in scenarios]
        if only in (None, "field", "driving"):  # the GV methods' field
            world.append(fit_job(f"gv{first}", towns[first] / "ground", f"ground{first}", gv_scene))
        if only in (None, "field"):  # the report's street views
            noprior = replace(fit, road_prior=False)
            world.append(fit_job(f"field{first}_noprior", towns[first] / "aerial", f"aerial{first}_noprior",
                                 noprior_scene, noprior, {**world_key, "fit": noprior.to_dict()}))
            fields[f"aerial{first}_noprior"] = f"field{first}_noprior"
        source: dict[str, Any] = {"scenarios": scenarios}
        real = "reference"
    else:
        dataset = Path(aerial)
        dataset = dataset.parent if dataset.name == "transforms.json" else dataset
        scenarios, scenes, gv_scene, noprior_scene, fields = [1], {1: out / "scenes" / "own"}, None, None, {}
        source = {"aerial": str(dataset.resolve()), "roads": str(Path(roads).resolve()) if roads else None}
        if only != "town":
            world.append(fit_job("field_own", dataset, "own", scenes[1], key={**world_key, **source}, roads=roads))
            fields["own"] = "field_own"
        # a reference town to deploy in comes with the capture's scene.json, beside its road network
        road_file = Path(roads) if roads else dataset / ROADS_FILE
        real = "reference" if (road_file.parent / SCENE_FILE).exists() else "surface"

    base = {**world_key, **source}
    drive_key = {k: v for k, v in p["driving"].items() if k != "routes"}  # each route is a stage of its own
    experiments: list[tuple[int, str, Any, Job]] = []
    for seed in protocol.experiment_seeds() if only in (None, "driving", "localization") else []:
        policies = out / "policies" / f"seed{seed}"
        if only in (None, "driving"):
            experiments += [(seed, "driving", route, Job(
                f"driving_{route_tag(route)}_seed{seed}", {**base, "driving": drive_key, "route": route, "seed": seed},
                partial(driving_experiment, protocol.driving, route, scenes[scenarios[0]], gv_scene, real,
                        policies=policies, seed=seed))) for route in protocol.driving.routes]
        if only in (None, "localization"):
            experiments += [(seed, "localization", k, Job(
                f"localization{k}_seed{seed}", {**base, "localization": p["localization"], "scenario": k, "seed": seed},
                partial(localization_experiment, protocol.localization, scenes[k], real, networks=policies,
                        seed=seed))) for k in scenarios]
    return Plan(world, experiments, scenes, gv_scene, noprior_scene, fields, real, source)


def reproduce(out: str | Path, protocol: Protocol, quiet: bool = False, command: str = "",
              aerial: str | Path | None = None, roads: str | Path | None = None, only: str | None = None,
              workers: int | None = None, rerun: bool = False) -> dict:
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
    out = Path(out)
    t_start = time.perf_counter()
    todo = plan(out, protocol, quiet, aerial, roads, only, rerun)
    stages = Stages(out, quiet)
    world = {job.name: stages.run(job.name, job.key, job.fn, rerun=job.rerun) for job in todo.world}
    if only in ("town", "field"):
        return {"stages": stages.ran}
    done = stages.run_many([(j.name, j.key, j.fn) for *_, j in todo.experiments], rerun=rerun,
                           workers=workers)
    if only is not None:
        return {"stages": stages.ran}
    runs: dict[int, dict] = {seed: {"driving": {}, "localization": {}} for seed in protocol.experiment_seeds()}
    for seed, table, row, job in todo.experiments:
        runs[seed][table][row] = done[job.name]
    results = _results(protocol, todo, world, runs, command)
    results["stage_seconds"], results["wall_seconds"] = dict(stages.seconds), time.perf_counter() - t_start
    _write_report(out, protocol, todo, runs, results)
    stages.log(f"report: {out / 'report.md'}")
    return results


def _results(protocol: Protocol, todo: Plan, world: dict[str, dict], runs: dict[int, dict], command: str) -> dict:
    """results.json's tables: every seed's, and their means with the spread."""
    routes, seeds = protocol.driving.routes, protocol.experiment_seeds()
    per_seed = {str(seed): {"table_i": {str(k): v["table"] for k, v in r["localization"].items()},
                            "table_ii": {str(t): {"route": route, **r["driving"][route]["table"]}
                                         for t, route in enumerate(routes, 1)},
                            "sanity": {route: r["driving"][route]["sanity"] for route in routes},
                            "dagger": {route: r["driving"][route].get("dagger", {}) for route in routes}}
                for seed, r in runs.items()}
    metrics = {label: world[name]["metrics"] for label, name in todo.fields.items()}
    return {
        "format": RESULTS_FORMAT, "format_version": RESULTS_VERSION, "command": command,
        "protocol": protocol.to_dict(), "source": todo.source, "deployed_in": todo.real, "seeds": seeds,
        "world_seed": protocol.world_seed, "versions": versions(),
        "table_i": aggregate([r["table_i"] for r in per_seed.values()]),
        "table_ii": aggregate([r["table_ii"] for r in per_seed.values()]),
        "sanity": aggregate([r["sanity"] for r in per_seed.values()]),
        "runs": per_seed,
        "fields": {label: {"aerial_psnr": m["aerial_holdout"]["psnr"], **m.get("street", {})}
                   for label, m in metrics.items()}}


def _write_report(out: Path, protocol: Protocol, todo: Plan, runs: dict[int, dict], results: dict) -> None:
    """The figures (the first seed's drives), the GIF of the best drive, results.json and report.md."""
    routes, seed = protocol.driving.routes, protocol.experiment_seeds()[0]
    scene, driving = todo.scenes[todo.first], runs[seed]["driving"]
    figures.trajectories_figure(out / "trajectories.png", scene, driving, routes)
    results["street_views"] = todo.noprior_scene is not None and todo.real == "reference"
    if todo.noprior_scene is not None and todo.real == "reference":
        figures.street_views(out / "street_views.png", scene, todo.noprior_scene, routes[0])
    curves = {route: {m: [run["dagger"][route][m] for run in results["runs"].values()]
                      for m in results["runs"][str(seed)]["dagger"][route]} for route in routes}
    results["dagger_figure"] = any(curves.values())
    if results["dagger_figure"]:
        floors = {route: results["sanity"][route]["expert"] for route in routes}
        starts = {route: {m: (DAGGER_METHODS[m], [run["table_ii"][str(t)][DAGGER_METHODS[m]]
                                                  for run in results["runs"].values()]) for m in curves[route]}
                  for t, route in enumerate(routes, 1)}
        figures.dagger_figure(out / "dagger.png", {r: c for r, c in curves.items() if c}, floors, starts)
    best = best_drive(results["runs"][str(seed)]["table_ii"])
    figures.drive_gif(out / "best_method.gif", scene, driving[best[1]]["paths"][best[2]], best[1], todo.real)
    results["best"] = {"trajectory": best[0], "route": best[1], "method": best[2], "seed": seed}
    atomic_write_bytes(out / "results.json", json.dumps(results, indent=1).encode())
    atomic_write_bytes(out / "report.md", report_markdown(results).encode())
