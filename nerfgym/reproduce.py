"""``nerfgym reproduce``: the paper's two tables in the reference town, end to end, in one command.

Stages, each cached in ``OUT/stages/NAME.json`` with the config that produced it (a rerun, or a
resume after a kill, skips every stage whose config is unchanged; fits resume from their
checkpoints):

1. ``town{k}``: build and capture scenario k (aerial and ground images) into ``OUT/towns/s{k}``.
2. ``field{k}``: fit a field to scenario k's aerial images, bake it into ``OUT/scenes/aerial{k}``;
   ``field1_noprior`` is the same without the road prior (for the figure), ``gv1`` a field fitted
   to scenario 1's ground images (the GV baselines), baked into ``OUT/scenes/ground1``.
3. ``driving_{route}`` (Table II, scenario 1): Imit (expert demos in the reference town), Imit+GV
   (plus perturbation views from the ground-view field), Ours (demos and perturbation views from
   the aerial field), Ours+GV (all of it); the same network and epochs for each; each deployed in
   the reference town with the safety driver (:mod:`nerfgym.agents.deploy`), beside the expert
   and a random policy.
4. ``localization{k}`` (Table I): Baseline (pose network trained on reference-town views), Ours
   (on aerial-field views at the same poses), Ours+IMU (Ours in the EKF); judged along the
   expert's drive of the ``outer`` route in the reference town of scenario k.
5. The report: ``report.md`` (tables laid out like the paper's, its numbers beside ours), figures,
   ``results.json`` with every number.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from nerfgym.errors import ConfigError
from nerfgym.io import atomic_write_bytes

STAGE_FORMAT, STAGE_VERSION = "nerfgym.reproduce_stage", 1
METHODS = ("Imit", "Imit+GV", "Ours", "Ours+GV")

# the paper's Tables I and II (Murali et al.): (position RMSE [m], yaw RMSE [deg][, interventions])
PAPER_TABLE_I = {1: {"Baseline": (0.13, 5.31), "Ours": (0.17, 7.82), "Ours+IMU": (0.11, 2.26)},
                 2: {"Baseline": (0.15, 7.89), "Ours": (0.21, 8.61), "Ours+IMU": (0.12, 1.59)},
                 3: {"Baseline": (0.12, 3.45), "Ours": (0.18, 7.44), "Ours+IMU": (0.09, 1.12)}}
PAPER_TABLE_II = {1: {"Imit": (0.39, 6.71, 10), "Imit+GV": (0.23, 3.89, 3), "Ours": (0.36, 7.39, 5),
                      "Ours+GV": (0.11, 2.21, 1)},
                  2: {"Imit": (0.27, 13.8, 5), "Imit+GV": (0.14, 7.29, 1), "Ours": (0.20, 7.47, 2),
                      "Ours+GV": (0.09, 3.73, 0)},
                  3: {"Imit": (0.34, 14.16, 8), "Imit+GV": (0.24, 10.60, 2), "Ours": (0.16, 10.75, 3),
                      "Ours+GV": (0.12, 3.57, 1)}}


@dataclass(frozen=True)
class Protocol:
    """The sizes of every stage. ``Protocol.quick()``, ``Protocol.full()`` and ``Protocol.tiny()`` (tests)."""

    seed: int = 0
    scenarios: tuple[int, ...] = (1, 2, 3)
    routes: tuple[str, ...] = ("loop", "outer", "zigzag")
    """Table II's trajectories 1-3, in order."""
    capture: dict = field(default_factory=dict)
    """CaptureConfig fields that differ from its defaults."""
    fit: dict = field(default_factory=dict)
    """FieldConfig fields that differ from its defaults (aerial, no-prior and ground-view fits alike)."""
    demos: int = 3
    """Expert episodes per route (in the reference town for Imit, in the field for Ours)."""
    noise: float = 0.1
    """Steering noise executed during the demos (the label stays the expert's)."""
    perturbations: int = 2000
    """Perturbation views per route and field."""
    epochs: int = 100
    """Training epochs of every network (steering and pose)."""
    pose_views: int = 4000
    """Training views of each pose network."""
    pose_lr_final: float | None = 1e-4
    """The pose networks' learning rate decays (cosine) from 1e-2 to this; None: constant."""
    localization_route: str = "outer"

    # fits stop at a step count, not at a time budget, so that a seed gives the same fields on any
    # machine (max_minutes is only a safety cap): 3600 steps take about 9 minutes on 2 cores
    @classmethod
    def full(cls, seed: int = 0) -> Protocol:
        return cls(seed=seed, fit={"max_steps": 3600, "max_minutes": 30.0})

    @classmethod
    def quick(cls, seed: int = 0) -> Protocol:
        return cls(seed=seed, capture={"lawnmower": 6, "orbit": 24, "ground_images": 100},
                   fit={"max_steps": 900, "max_minutes": 10.0, "resolution": 256, "coarse_stages": 1,
                        "upsample_steps": [150]},
                   demos=2, perturbations=800, epochs=15, pose_views=2000)

    @classmethod
    def tiny(cls, seed: int = 0) -> Protocol:
        return cls(seed=seed, scenarios=(1,), routes=("loop",),
                   capture={"aerial_width": 48, "aerial_height": 36, "lawnmower": 3, "orbit": 6, "ground_images": 12,
                            "ground_width": 32, "ground_height": 24},
                   fit={"max_steps": 40, "resolution": 64, "coarse_stages": 0, "upsample_steps": [],
                        "batch_rays": 1024, "eval_every": 1000},
                   demos=1, perturbations=64, epochs=2, pose_views=128)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(asdict(self)))


class Stages:
    """Runs named stages once: a stage's result is kept in ``out/stages/NAME.json`` with its config."""

    def __init__(self, out: Path, quiet: bool = False) -> None:
        self.out, self.quiet = out, quiet
        (out / "stages").mkdir(parents=True, exist_ok=True)
        self.log_path = out / "reproduce.log"
        self.seconds: dict[str, float] = {}

    def log(self, message: str) -> None:
        line = f"{time.strftime('%H:%M:%S')} {message}"
        with open(self.log_path, "a") as f:
            f.write(line + "\n")
        if not self.quiet:
            print(line, flush=True)

    def run(self, name: str, config: dict, fn) -> dict:
        path = self.out / "stages" / f"{name}.json"
        config = json.loads(json.dumps(config))
        if path.exists():
            try:
                record = json.loads(path.read_text())
                if record.get("format_version") == STAGE_VERSION and record.get("config") == config:
                    self.seconds[name] = record["seconds"]
                    self.log(f"{name}: cached ({record['seconds']:.0f} s when it ran)")
                    return record["result"]
            except (json.JSONDecodeError, KeyError):
                pass
            self.log(f"{name}: cached result is stale or unreadable, running again")
        self.log(f"{name}: running")
        t0 = time.perf_counter()
        result = fn()
        self.seconds[name] = time.perf_counter() - t0
        record = {"format": STAGE_FORMAT, "format_version": STAGE_VERSION, "config": config, "result": result,
                  "seconds": self.seconds[name]}
        atomic_write_bytes(path, json.dumps(record, indent=1).encode())
        self.log(f"{name}: done in {self.seconds[name]:.0f} s")
        return result


def reproduce(out: str | Path, protocol: Protocol, quiet: bool = False, command: str = "",
              aerial: str | Path | None = None, roads: str | Path | None = None) -> dict:
    """Run every stage of ``protocol`` into folder ``out``; returns results.json's content.

    With ``aerial`` (a folder or file: a user's aerial ``transforms.json``) the same protocol runs on
    that capture instead of the three generated scenarios: one field (the road network ``roads``,
    by default ``road_network.json`` beside the dataset), ``protocol.routes`` as the trajectories
    (named routes or intersections separated by spaces). Where no reference town sits beside the
    dataset (``scene.json``), there is no ground truth to deploy in: the field-trained methods are
    driven in the field and those that need the reference town or its ground images (Imit, Imit+GV,
    Ours+GV, Baseline) are left out.
    """
    from nerfgym.capture import CaptureConfig
    from nerfgym.field.config import FieldConfig

    out = Path(out)
    stages = Stages(out, quiet)
    p = protocol.to_dict()
    t_start = time.perf_counter()
    try:
        capture = replace(CaptureConfig(), **protocol.capture)
        fit = FieldConfig.from_dict({**FieldConfig().to_dict(), **protocol.fit, "seed": protocol.seed})
    except (TypeError, ConfigError) as e:
        raise ConfigError(f"reproduce: protocol's capture or fit options are invalid: {e}") from None
    noprior = replace(fit, road_prior=False)
    gv_scene: Path | None = None
    noprior_scene: Path | None = None
    if aerial is None:
        scenarios = list(protocol.scenarios)
        towns = {k: out / "towns" / f"s{k}" for k in scenarios}
        scenes = {k: out / "scenes" / f"aerial{k}" for k in scenarios}
        for k in scenarios:
            stages.run(f"town{k}", {"scenario": k, "seed": protocol.seed, "capture": p["capture"]},
                       lambda k=k: _town(towns[k], k, protocol.seed, capture, quiet))
            stages.run(f"field{k}", {"town": p["capture"], "fit": fit.to_dict()},
                       lambda k=k: _field(towns[k] / "aerial", out / "fields" / f"aerial{k}", scenes[k], fit, quiet))
        first = scenarios[0]
        gv_scene = out / "scenes" / f"ground{first}"
        stages.run(f"gv{first}", {"town": p["capture"], "fit": fit.to_dict()},
                   lambda: _field(towns[first] / "ground", out / "fields" / f"ground{first}", gv_scene, fit, quiet))
        noprior_scene = out / "scenes" / f"aerial{first}_noprior"
        stages.run(f"field{first}_noprior", {"town": p["capture"], "fit": noprior.to_dict()},
                   lambda: _field(towns[first] / "aerial", out / "fields" / f"aerial{first}_noprior",
                                  noprior_scene, noprior, quiet))
        source: dict[str, Any] = {"scenarios": scenarios}
    else:
        dataset = Path(aerial)
        dataset = dataset.parent if dataset.name == "transforms.json" else dataset
        first, scenarios = 1, [1]
        scenes = {1: out / "scenes" / "own"}
        source = {"aerial": str(dataset.resolve()), "roads": str(Path(roads).resolve()) if roads else None}
        stages.run("field_own", {"fit": fit.to_dict(), **source},
                   lambda: _field(dataset, out / "fields" / "own", scenes[1], fit, quiet, roads))
    real = "reference" if (scenes[first] / "scene.json").exists() else "field"

    # each stage's key: the protocol fields it reads, and what it was built on
    base = {"seed": protocol.seed, "epochs": protocol.epochs, "capture": p["capture"], "fit": fit.to_dict(), **source}
    drive_key = {**base, **{k: p[k] for k in ("demos", "noise", "perturbations")}}
    pose_key = {**base, **{k: p[k] for k in ("pose_views", "pose_lr_final", "localization_route")}}
    driving = {}
    for route in protocol.routes:
        driving[route] = stages.run(f"driving_{route.replace(' ', '_')}", drive_key, lambda route=route: _driving(
            out, scenes[first], gv_scene, route, protocol, real))
    localization = {}
    for k in scenarios:
        localization[k] = stages.run(f"localization{k}", pose_key, lambda k=k: _localization(
            out, scenes[k], protocol, real, protocol.localization_route))

    results: dict[str, Any] = {
        "format": "nerfgym.reproduce_results", "format_version": 1, "command": command, "protocol": p,
        "source": source, "deployed_in": real, "seed": protocol.seed, "versions": _versions(),
        "table_i": {str(k): v["table"] for k, v in localization.items()},
        "table_ii": {str(t): {"route": r, **driving[r]["table"]} for t, r in enumerate(protocol.routes, 1)},
        "sanity": {r: driving[r]["sanity"] for r in protocol.routes},
        "stage_seconds": dict(stages.seconds), "wall_seconds": time.perf_counter() - t_start}
    _figures(out, scenes[first], driving, protocol)
    best = _best(results["table_ii"])
    results["street_views"] = noprior_scene is not None and real == "reference"
    if noprior_scene is not None and real == "reference":
        _street_views(out, scenes[first], noprior_scene, protocol.routes[0])
    _video(out, scenes[first], driving[best[1]]["paths"][best[2]], best[1], real, out / "best_method.gif")
    results["best"] = {"trajectory": best[0], "route": best[1], "method": best[2]}
    atomic_write_bytes(out / "results.json", json.dumps(results, indent=1).encode())
    atomic_write_bytes(out / "report.md", _report(results).encode())
    stages.log(f"report: {out / 'report.md'}")
    return results


# -- stages ---------------------------------------------------------------------------------------------

def _town(folder: Path, scenario: int, seed: int, capture, quiet: bool) -> dict:
    from nerfgym.capture import capture_town
    from nerfgym.town import TownConfig

    times = capture_town(folder, TownConfig(seed=seed, scenario=scenario), capture, progress=not quiet,
                         export_mesh=False)
    return {"folder": str(folder), "seconds": times}


def _field(dataset: Path, run: Path, scene: Path, fit, quiet: bool, roads: str | Path | None = None) -> dict:
    from nerfgym.field.bake import bake_run
    from nerfgym.field.evaluate import evaluate
    from nerfgym.field.trainer import Trainer

    trainer = Trainer(dataset, run, fit, roads=roads)
    trainer.resume()
    trainer.run(progress=not quiet)
    metrics = evaluate(run, trainer=trainer, n_street=10)
    bake_run(run, scene)
    return {"run": str(run), "scene": str(scene), "steps": trainer.step, "metrics": metrics}


def route_arg(spec: str) -> str | list[str]:
    """A route as given on the command line: a name ("loop") or intersections separated by spaces ("0,0 1,0")."""
    parts = spec.split()
    return parts[0] if len(parts) == 1 else parts


def _driving(out: Path, scene: Path, gv_scene: Path | None, route: str, protocol: Protocol, real: str) -> dict:
    """Train the driving methods the data allows on ``route`` and deploy each where ``real`` says.

    ``real``: "reference" (a reference town: every method, deployed there) or "field" (a user's capture:
    no ground truth to collect Imit demos in, so Ours only, driven in the field)."""
    import gymnasium as gym

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.agents.augment import AugmentConfig, augmentation_views
    from nerfgym.agents.bc import BCConfig, train_bc
    from nerfgym.agents.demos import collect_demos
    from nerfgym.agents.deploy import deploy

    seed, n, where = protocol.seed, protocol.perturbations, route_arg(route)

    def make(s: Path, renderer: str):
        return gym.make("NerfCity-v0", scene=str(s), route=where, renderer=renderer, start=0.0)

    aerial = make(scene, "field")
    ours = collect_demos(aerial, protocol.demos, seed=seed, noise=protocol.noise)
    ours_pert = augmentation_views(aerial, AugmentConfig(views=n, seed=seed))
    data: dict[str, list[dict]] = {"Ours": [ours, ours_pert]}
    if real == "reference":
        imit = collect_demos(make(scene, "reference"), protocol.demos, seed=seed, noise=protocol.noise)
        data["Imit"] = [imit]
        if gv_scene is not None:
            gv_pert = augmentation_views(make(gv_scene, "field"), AugmentConfig(views=n, seed=seed + 1))
            data["Imit+GV"] = [imit, gv_pert]
            data["Ours+GV"] = [imit, gv_pert, ours, ours_pert]
    table, paths = {}, {}
    tag = route.replace(" ", "_").replace(",", "-")
    for method in [m for m in METHODS if m in data]:
        parts = data[method]
        images = np.concatenate([d["images"] for d in parts])
        actions = np.concatenate([d["actions"] for d in parts])
        policy, _ = train_bc(images, actions, BCConfig(epochs=protocol.epochs, seed=seed), progress=False)
        policy.save(out / "policies" / f"{tag}_{method}.pt")
        r = deploy(policy, where, real, seed=seed, scene=str(scene))
        paths[method] = r.pop("path").tolist()
        table[method] = {"position_rmse_m": r["position_rmse_m"], "yaw_rmse_deg": r["yaw_rmse_deg"],
                         "body_yaw_rmse_deg": r["body_yaw_rmse_deg"], "interventions": r["interventions"],
                         "samples": len(images), "steps": r["steps"]}

    class Random:
        rng = np.random.default_rng(seed)

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return self.rng.uniform(-1, 1, 1).astype(np.float32), None

    expert = deploy(None, where, real, seed=seed, scene=str(scene))
    rand = deploy(Random(), where, real, seed=seed, scene=str(scene))
    paths["expert"] = expert.pop("path").tolist()
    sanity = {name: {"interventions": r["interventions"], "position_rmse_m": r["position_rmse_m"]}
              for name, r in (("expert", expert), ("random", rand))}
    return {"table": table, "sanity": sanity, "paths": paths, "deployed_in": real}


def _localization(out: Path, scene: Path, protocol: Protocol, real: str, route: str) -> dict:
    import gymnasium as gym

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.agents.bc import BCConfig
    from nerfgym.agents.expert import expert_drive
    from nerfgym.agents.localize import ImuConfig, drivable_poses, ekf_track, pose_rmse, simulate_imu, train_pose

    seed = protocol.seed
    fleet = gym.make("NerfCity-v0", scene=str(scene)).unwrapped.fleet  # type: ignore[attr-defined]
    poses = drivable_poses(fleet.scene.road, protocol.pose_views, np.random.default_rng(seed))
    val = drivable_poses(fleet.scene.road, max(64, protocol.pose_views // 8), np.random.default_rng(seed + 1))

    env = gym.make("NerfCity-v0", scene=str(scene), route=route_arg(route), renderer=real, start=0.0)
    frames_a, truth_a = expert_drive(env, seed)
    dt = fleet.config.dt
    table = {}
    methods = (("Baseline", "reference"), ("Ours", "field")) if real == "reference" else (("Ours", "field"),)
    for method, kind in methods:
        cfg = BCConfig(epochs=protocol.epochs, lr_final=protocol.pose_lr_final, seed=seed)
        net, _ = train_pose(fleet.views(poses, kind), poses, fleet.scene.bounds, cfg, progress=False)
        net.save(out / "policies" / f"pose_{scene.name}_{method}.pt")
        estimates = net.predict(frames_a)
        table[method] = pose_rmse(estimates, truth_a)
        if method == "Ours":
            imu = ImuConfig(seed=seed)
            rate, speed = simulate_imu(truth_a, dt, imu)
            fused, stats = ekf_track(estimates, rate, speed, dt, net.error_std(fleet.views(val, "field"), val), imu,
                                     start=truth_a[0], reinit_after=None)
            table["Ours+IMU"] = {**pose_rmse(fused, truth_a), "estimates_used": stats["used"]}
    return {"table": table, "frames": len(frames_a), "deployed_in": real}


# -- report ---------------------------------------------------------------------------------------------

def _versions() -> dict:
    import gymnasium
    import numba
    import torch

    import nerfgym

    return {"nerfgym": getattr(nerfgym, "__version__", "0.1.0"), "python": sys.version.split()[0],
            "numpy": np.__version__, "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numba": numba.__version__, "machine": f"{platform.machine()}, {platform.processor() or platform.system()}"}


def _figures(out: Path, scene: Path, driving: dict, protocol: Protocol) -> None:
    from nerfgym.envs.scene import load_scene
    from nerfgym.plots import draw_roads, pyplot, save_figure

    s = load_scene(str(scene))
    n = len(protocol.routes)
    fig, axes = pyplot().subplots(1, n, figsize=(4 * n, 4), dpi=110, squeeze=False)
    for ax, (t, route) in zip(axes[0], enumerate(protocol.routes, 1), strict=True):
        draw_roads(ax, s)
        for i, (name, path) in enumerate(driving[route]["paths"].items()):
            xy = np.asarray(path)[:, :2]
            ax.plot(xy[:, 0], xy[:, 1], lw=2 if name == "expert" else 1, color="k" if name == "expert" else f"C{i}",
                    label=name)
        ax.set_title(f"trajectory {t} ({route})")
    axes[0][0].legend(fontsize=7)
    save_figure(fig, out / "trajectories.png")


def _best(table_ii: dict) -> tuple[str, str, str]:
    """(trajectory, route, method) of the best drive: fewest interventions, then the lowest position RMSE."""
    cells = [(r[m]["interventions"], r[m]["position_rmse_m"], t, r["route"], m)
             for t, r in table_ii.items() for m in METHODS if m in r]
    return min(cells)[2:]


def _street_views(out: Path, scene: Path, noprior: Path, route: str, n: int = 4) -> None:
    """Street views along ``route``: the field with the road prior | without it | the reference town."""
    import cv2

    from nerfgym.cameras import Camera
    from nerfgym.envs.city import Fleet
    from nerfgym.envs.config import CityConfig
    from nerfgym.envs.scene import load_scene
    from nerfgym.io import write_png

    fleet = Fleet(CityConfig(scene=str(scene), route=route), 1)
    s = fleet.route.length * (np.arange(n) + 0.5) / n
    xy, h = fleet.route.at(s)
    c2w = fleet.camera_poses(np.concatenate([xy, h[:, None]], 1))
    cam = Camera.from_fov(192, 144, fleet.config.hfov)
    columns = [load_scene(str(scene)).renderer("field").render(c2w, cam)[0],
               load_scene(str(noprior)).renderer("field").render(c2w, cam)[0],
               load_scene(str(scene)).renderer("reference").render(c2w, cam)[0]]
    grid = np.concatenate([np.concatenate(list(row), 1) for row in zip(*columns, strict=True)], 0)
    for j, label in enumerate(("field, road prior", "field, no prior", "reference")):
        cv2.putText(grid, label, (j * 192 + 4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    write_png(out / "street_views.png", np.ascontiguousarray(grid))


def _video(out: Path, scene: Path, path: list, route: str, renderer: str, target: Path, every: int = 2) -> None:
    """An animated GIF of a driven path: the map with the car and its camera's view (``renderer``) inset."""
    import io

    from PIL import Image

    from nerfgym.envs.city import Fleet
    from nerfgym.envs.config import CityConfig
    from nerfgym.envs.viz import map_frame

    fleet = Fleet(CityConfig(scene=str(scene), route=route_arg(route), renderer=renderer), 1)
    frames = []
    for x, y, yaw in np.asarray(path)[::every]:
        fleet.x[0], fleet.y[0], fleet.yaw[0] = x, y, yaw
        view = fleet.observe()[0]
        frames.append(Image.fromarray(map_frame(fleet, 0, view)).resize((256, 256)))
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=100 * every, loop=0)
    atomic_write_bytes(target, buf.getvalue())


def _cell(v: float, digits: int = 2) -> str:
    return f"{v:.{digits}f}" if np.isfinite(v) else "n/a"


def _report(results: dict) -> str:
    lines = ["# nerfgym reproduce: report", "", f"Command: `{results['command']}`  ", f"Seed: {results['seed']}  ",
             "Versions: " + ", ".join(f"{k} {v}" for k, v in results["versions"].items()), "",
             f"Wall time: {results['wall_seconds'] / 60:.1f} min this run; the stages took "
             f"{sum(results['stage_seconds'].values()) / 60:.1f} min when they ran ("
             + ", ".join(f"{k} {v:.0f} s" for k, v in results["stage_seconds"].items()) + ")", "",
             "Deployed in: " + ("the reference town." if results["deployed_in"] == "reference"
                                else "the field (no reference town beside the capture)."), "",
             "## Table I: localization (ours | paper)", "",
             "| scenario | method | position RMSE [m] | yaw RMSE [deg] |", "|---|---|---|---|"]
    for k, rows in results["table_i"].items():
        for method, r in rows.items():
            pi = PAPER_TABLE_I.get(int(k), {}).get(method)
            ref, ref_yaw = (f" \\| {pi[0]:.2f}", f" \\| {pi[1]:.2f}") if pi else ("", "")
            lines.append(f"| {k} | {method} | {_cell(r['position_rmse_m'])}{ref} | "
                         f"{_cell(r['yaw_rmse_deg'])}{ref_yaw} |")
    lines += ["", "## Table II: end-to-end driving (ours | paper)", "",
              "| trajectory | method | position RMSE [m] | yaw RMSE [deg] | interventions |", "|---|---|---|---|---|"]
    for t, rows in results["table_ii"].items():
        route = rows["route"]
        for method in [m for m in METHODS if m in rows]:
            r = rows[method]
            pii = PAPER_TABLE_II.get(int(t), {}).get(method)
            pr = (f" \\| {pii[0]:.2f}", f" \\| {pii[1]:.2f}", f" \\| {pii[2]}") if pii else ("", "", "")
            lines.append(f"| {t} ({route}) | {method} | {_cell(r['position_rmse_m'])}{pr[0]} | "
                         f"{_cell(r['yaw_rmse_deg'])}{pr[1]} | {r['interventions']}{pr[2]} |")
    lines += ["", "Yaw RMSE in Table II: the car's direction of travel against the route's tangent (the body's yaw "
              "differs by the slip angle in curves; `body_yaw_rmse_deg` in results.json).",
              "Sanity: " + "; ".join(f"{route}: expert {s['expert']['interventions']} interventions, random "
                                         f"{s['random']['interventions']}" for route, s in results["sanity"].items()),
              f"Best drive: trajectory {results['best']['trajectory']} ({results['best']['route']}), "
              f"{results['best']['method']}: `best_method.gif`.", "",
              "![trajectories](trajectories.png)", ""]
    if results["street_views"]:
        lines += ["Street views along trajectory 1: the aerial field with the road prior | without it | the reference.",
                  "", "![street views](street_views.png)", ""]
    return "\n".join(lines)
