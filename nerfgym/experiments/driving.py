"""Table II, end-to-end driving: each method's data, the same network and budget for all, and each policy
deployed with a safety driver (:func:`nerfgym.agents.deploy.deploy`).

Methods and their data (``DATA``, described by ``DATA_TEXT``): Imit, demos driven in the reference town as a
person drives (with a slow wander the driver corrects); Imit+GV, plus perturbation views rendered from a field
fitted to the ground images; Ours, the expert's demos and perturbation views in the aerial field; Ours+GV, all of
it. ``Ours-demos`` (the aerial field's demos alone) is an ablation outside the paper's table. Ours+DAgger and
Ours+GV+DAgger (``DAGGER_METHODS``, a stated deviation) start from Ours' and Ours+GV's data with the field's demos
after the first given to DAgger's drives instead (:class:`~nerfgym.experiments.protocol.DaggerProtocol`): the
policy drives in the aerial field on the real car, mixed with the expert, and the expert labels every frame.
Every policy is deployed on the protocol's real car (``DrivingProtocol.car``) in the reference town.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from nerfgym.envs.realcar import RealCar
from nerfgym.errors import ConfigError
from nerfgym.experiments.protocol import DrivingProtocol
from nerfgym.experiments.seeds import experiment_seeds
from nerfgym.scale import at_scale

PAPER_METHODS = ("Imit", "Imit+GV", "Ours", "Ours+GV")
DAGGER_METHODS = {"Ours+DAgger": "Ours", "Ours+GV+DAgger": "Ours+GV"}
"""Each DAgger row and the row whose data it starts from."""
TABLE_II_METHODS = PAPER_METHODS + tuple(DAGGER_METHODS)
"""Table II's rows in the report: the paper's, then DAgger's (a stated deviation)."""
DATA = {"Imit": ("reference_demos",), "Imit+GV": ("reference_demos", "gv_perturbations"),
        "Ours": ("field_demos", "field_perturbations"),
        "Ours+GV": ("reference_demos", "gv_perturbations", "field_demos", "field_perturbations"),
        "Ours-demos": ("field_demos",)}
DATA |= {method: (*DATA[base], "dagger_drives") for method, base in DAGGER_METHODS.items()}

DATA_TEXT = {"reference_demos": "human-like demos in the reference town",
             "gv_perturbations": "perturbation views of the ground-view field",
             "field_demos": "the expert's demos in the aerial field",
             "field_perturbations": "perturbation views of the aerial field",
             "dagger_drives": "DAgger's drives in the aerial field on the real car, labelled by the expert (in "
                              "place of the expert's demos in the aerial field after the first)"}


def route_arg(spec: str) -> str | list[str]:
    """A route as given on the command line: a name ("loop") or intersections separated by spaces ("0,0 1,0")."""
    parts = spec.split()
    return parts[0] if len(parts) == 1 else parts


def route_tag(spec: str) -> str:
    """A route as a file-name part: "0,0 1,0" -> "0-0_1-0"."""
    return spec.replace(" ", "_").replace(",", "-")


class RandomPolicy:
    """Uniform random steering: the lower bound every method should beat."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.rng.uniform(-1, 1, 1).astype(np.float32), None


def deploy_row(policy, route: str, real: str, scene: Path | None, seed: int, car: RealCar | None = None,
               **options) -> dict:
    """Deploy ``policy`` (None: the expert; ``options["expert"]``, its config) along ``route`` in ``real``
    ("reference" or "surface") of ``scene``, on ``car`` (None: the ideal car), with the env's ``options``:
    interventions, position RMSE, course and body yaw RMSE (see :mod:`nerfgym.agents.deploy`), steps and the driven
    path (T, 3) as a list."""
    from nerfgym.agents.deploy import deploy

    r = deploy(policy, route_arg(route), real, seed=seed, scene=None if scene is None else str(scene),
               **(car or RealCar.ideal()).options(), **options)
    return {"position_rmse_m": r["position_rmse_m"], "course_rmse_deg": r["course_rmse_deg"],
            "body_yaw_rmse_deg": r["body_yaw_rmse_deg"], "interventions": r["interventions"], "steps": r["steps"],
            "path": r["path"].tolist()}


def driving_experiment(protocol: DrivingProtocol, route: str, scene: Path | None = None,
                       gv_scene: Path | None = None, real: str = "reference",
                       methods: tuple[str, ...] = TABLE_II_METHODS, policies: Path | None = None,
                       seed: int = 0, streams: dict[str, int] | None = None) -> dict:
    """Train every method of ``methods`` that the data allows on ``route`` and deploy each in ``real``, as the
    experiment run ``seed`` (each part seeded by its stream of :func:`nerfgym.experiments.seeds.experiment_seeds`).

    ``scene``: the aerial field's scene folder (None: the default town); ``gv_scene``: the ground-view
    field's (None: no GV methods). ``real``: "reference" (the reference town: every method, deployed
    there) or "surface" (a user's capture with no reference town: the field-trained methods only, driven
    in the field). Policies are saved into ``policies`` when given. ``streams``: seeds of some streams in place of
    run ``seed``'s (an ablation of one stream's spread: ``{"training": derive(k, "training")}`` retrains the same
    data with another seed).

    The DAgger rows run when ``protocol.dagger.iterations`` > 0 and their start row's data are there.

    Returns ``table`` (a row per method: RMSEs, interventions, samples, steps), ``sanity`` (the expert
    and a random policy), ``paths`` (every driven path, the expert's included), ``dagger`` (per DAgger row, the
    rows of :func:`~nerfgym.agents.dagger.dagger` after each iteration, each deployed as the table's rows are) and
    ``deployed_in``.
    """
    import gymnasium as gym

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.agents.augment import augmentation_views
    from nerfgym.agents.bc import train_bc
    from nerfgym.agents.demos import collect_demos

    p, where = protocol, route_arg(route)
    seeds = experiment_seeds(seed)
    if set(streams or {}) - set(seeds):
        raise ConfigError(f"driving_experiment: streams {sorted(set(streams or {}) - set(seeds))} unknown, expected "
                          f"some of {sorted(seeds)}")
    seeds |= streams or {}
    scene_arg = None if scene is None else str(scene)
    opts = p.env_options()

    def env(s: str | None, renderer: str):
        return gym.make("NerfCity-v0", scene=s, route=where, renderer=renderer, start=0.0, **opts)

    available = {"field_demos", "field_perturbations"} | ({"dagger_drives"} if p.dagger.iterations else set())
    if real == "reference":
        available |= {"reference_demos"} | ({"gv_perturbations"} if gv_scene is not None else set())
    chosen = [m for m in methods if set(DATA[m]) <= available]
    needed = {part for m in chosen for part in DATA[m]}
    data: dict[str, dict] = {}
    aerial = env(scene_arg, p.renderer)
    p = at_scale(p, aerial.unwrapped.scene.scale)  # the lengths left None, at the scene's scale
    if "field_demos" in needed:
        data["field_demos"] = collect_demos(aerial, p.demos, seed=seeds["demos"], noise=p.noise, expert=p.expert)
    if "field_perturbations" in needed:
        data["field_perturbations"] = augmentation_views(aerial, p.augment, seeds["field_views"])
    if "reference_demos" in needed:
        data["reference_demos"] = collect_demos(env(scene_arg, "reference"), p.demos, seed=seeds["demos"],
                                                noise=p.noise, wander=p.wander, expert=p.expert)
    if "gv_perturbations" in needed:
        data["gv_perturbations"] = augmentation_views(env(str(gv_scene), p.renderer), p.augment,
                                                      seeds["gv_views"])

    car = (p.car or RealCar.for_car(aerial.unwrapped.config.car)) if real == "reference" else RealCar.ideal()
    # the real car drives in the real town

    def deployed(policy) -> dict:
        return deploy_row(policy, route, real, scene, seeds["deploy"], car, **opts)

    first_demo = int(np.sum(data["field_demos"]["episodes"] == 0)) if "field_demos" in data else 0
    table, paths, curves = {}, {}, {}
    for method in chosen:
        # DAgger's drives take the place of the field's demos after the first (the stack's first_demo frames)
        cut = {part: first_demo if part == "field_demos" and method in DAGGER_METHODS else None
               for part in DATA[method]}
        images = np.concatenate([data[part]["images"][:n] for part, n in cut.items() if part in data])
        actions = np.concatenate([data[part]["actions"][:n] for part, n in cut.items() if part in data])
        if method in DAGGER_METHODS:
            steps = p.dagger.steps(len(data["field_demos"]["images"]) - first_demo)
            policy, curves[method], row = _dagger(p, images, actions, scene_arg, where, car, seeds, deployed, opts,
                                                  steps)
        else:
            policy, _ = train_bc(images, actions, p.training(seeds["training"]), progress=False)
            row = {**deployed(policy), "samples": len(images)}
        if policies is not None:
            policy.save(policies / f"{route_tag(route)}_{method}.pt")
        paths[method] = row.pop("path")
        table[method] = row
    expert = deploy_row(None, route, real, scene, seeds["deploy"], car, expert=p.expert, **opts)
    rand = deploy_row(RandomPolicy(seeds["random_policy"]), route, real, scene, seeds["deploy"], car, **opts)
    paths["expert"] = expert["path"]
    sanity = {name: {key: r[key] for key in ("interventions", "position_rmse_m", "course_rmse_deg")}
              for name, r in (("expert", expert), ("random", rand))}
    return {"table": table, "sanity": sanity, "paths": paths, "dagger": curves, "deployed_in": real}


def _dagger(p: DrivingProtocol, images: np.ndarray, actions: np.ndarray, scene: str | None, route, car: RealCar,
            seeds: dict[str, int], deployed, opts: dict, steps: int) -> tuple[Any, list[dict], dict]:
    """A DAgger row from (images, actions): ``p.dagger.iterations`` iterations of drives of ``steps`` steps from
    random points of ``route`` in the aerial field on ``car``, each iteration's policy deployed (``deployed``).
    Returns the last policy, the rows after each iteration and the last policy's deployed row (with its samples)."""
    import gymnasium as gym

    from nerfgym.agents.dagger import bc_trainer, dagger

    field = gym.make("NerfCity-v0", scene=scene, route=route, renderer=p.renderer, start="random",
                     **car.options(), **opts)
    last: dict = {}

    def evaluate(policy) -> dict:
        last.clear()
        last.update(deployed(policy))
        return {k: last[k] for k in ("interventions", "position_rmse_m", "course_rmse_deg")}

    policy, curve = dagger(field, images, actions, bc_trainer(p.training(seeds["training"]), p.dagger.warm),
                           iterations=p.dagger.iterations, episodes=p.dagger.episodes, beta=p.dagger.beta,
                           seed=seeds["dagger"], max_steps=steps, evaluate=evaluate,
                           expert=p.expert)
    return policy, curve, {**last, "samples": curve[-1]["samples"]}
