"""Behaviour cloning among other cars: demos driven with traffic, deployed in the reference town with traffic.

Per seed, on one route: the expert's demos driven in the field with ``traffic=N`` (written as a local Minari dataset
under ``OUT/minari`` and read back, as ``nerfgym collect --traffic N --format minari`` writes them) plus
perturbation views (Algorithm 2) train the paper's network ("Ours, traffic"); the same recipe with demos driven on
empty roads ("Ours, no traffic"). Each policy, and the expert, then drives the route in the reference town among N
cars with the safety driver (a collision is an intervention). Under ``control="steer"`` the car's speed is the
cruise control's (IDM): the policies steer. Writes ``OUT/traffic.json`` and ``OUT/traffic.md``: collisions,
interventions and path RMSE, the mean and the spread over seeds; and ``OUT/traffic.png``, the map and the camera.

Run: python examples/traffic.py --out runs/traffic [--cars 8] [--route loop] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.augment import AugmentConfig, augmentation_views
from nerfgym.agents.bc import train_bc
from nerfgym.agents.demos import collect_demos, collect_rollouts, load_dataset
from nerfgym.agents.deploy import deploy
from nerfgym.agents.minari_io import save_minari
from nerfgym.experiments import DrivingProtocol
from nerfgym.experiments.driving import route_arg
from nerfgym.experiments.seeds import derive
from nerfgym.io import atomic_write_bytes

ROWS = ("expert", "Ours, traffic", "Ours, no traffic")
METRICS = ("collisions", "interventions", "position_rmse_m", "finished")


def run_seed(route: str, cars: int, protocol: DrivingProtocol, seed: int, minari_id: str) -> dict[str, dict]:
    """The three rows of one seed: deployment results in the reference town with ``cars`` cars."""
    seeds = {k: derive(seed, k) for k in ("demos", "field_views", "training", "deploy")}
    where = route_arg(route)  # a name, or intersections separated by spaces
    busy = gym.make("NerfCity-v0", route=where, start=0.0, traffic=cars)
    empty = gym.make("NerfCity-v0", route=where, start=0.0)
    drives = collect_rollouts(busy, protocol.demos, seed=seeds["demos"], noise=protocol.noise)
    save_minari(minari_id, busy, drives, {"route": route, "traffic": cars, "seed": seed})
    with_traffic, _ = load_dataset(minari_id)  # the arrays BC reads, through Minari
    without = collect_demos(empty, protocol.demos, seed=seeds["demos"], noise=protocol.noise)
    views = augmentation_views(empty, protocol.augment, seeds["field_views"])  # poses off the route, no cars
    rows = {"expert": deploy(None, where, "reference", seed=seeds["deploy"], traffic=cars)}
    for name, demos in (("Ours, traffic", with_traffic), ("Ours, no traffic", without)):
        images = np.concatenate([demos["images"], views["images"]])
        actions = np.concatenate([demos["actions"], views["actions"]])
        policy, _ = train_bc(images, actions, protocol.training(seeds["training"]), progress=False)
        rows[name] = deploy(policy, where, "reference", seed=seeds["deploy"], traffic=cars)
    return {k: {m: float(v[m]) for m in METRICS} for k, v in rows.items()}


def picture(path: Path, route: str, cars: int, seed: int) -> None:
    """The map with the cars and, beside it, the car's camera at 256x256 (the surface bake), at the first moment the
    expert drives behind another car (or after 300 steps)."""
    from nerfgym.agents.expert import PurePursuitExpert
    from nerfgym.io import write_png

    env = gym.make("NerfCity-v0", route=route_arg(route), traffic=cars, width=256, height=256,
                   render_mode="rgb_array")
    obs, info = env.reset(seed=seed)
    expert = PurePursuitExpert(env)
    for _ in range(300):
        if 0.2 < info.get("gap", np.inf) < 0.8:
            break
        obs, _, term, trunc, info = env.step(expert.predict(obs)[0])
        if term or trunc:
            obs, info = env.reset()
    view = np.repeat(np.repeat(obs, 2, 0), 2, 1)
    write_png(path, np.concatenate([env.render(), view], 1))


def markdown(results: dict, args: argparse.Namespace) -> str:
    lines = [f"# Behaviour cloning with traffic ({args.route}, traffic={args.cars}, seeds {args.seeds})", "",
             "Deployed in the reference town among the same number of cars, with the safety driver; mean +- standard "
             "deviation over seeds.", "", "| policy | collisions | interventions | position RMSE [m] | finished |",
             "|---|---|---|---|---|"]
    for row in ROWS:
        cells = []
        for m in METRICS:
            v = np.array([results[str(s)][row][m] for s in args.seeds])
            cells.append(f"{v.mean():.3f} +- {v.std():.3f}" if m == "position_rmse_m" else f"{v.mean():.1f} +- "
                         f"{v.std():.1f}")
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    per_seed = ", ".join(f"seed {s}: " + " / ".join(f"{results[str(s)][r]['collisions']:.0f}" for r in ROWS)
                         for s in args.seeds)
    lines += ["", f"Collisions per seed (expert / traffic / no traffic): {per_seed}.", "",
              f"Reproduce: python examples/traffic.py --out {args.out} --cars {args.cars} --route {args.route} "
              f"--seeds {' '.join(map(str, args.seeds))} --views {args.views} --epochs {args.epochs}"]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/traffic")
    parser.add_argument("--cars", type=int, default=8, help="traffic=N, for the demos and the deployment")
    parser.add_argument("--route", default="loop",
                        help='a named route, or intersections separated by spaces ("0,0 1,0")')
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--views", type=int, default=1000, help="perturbation views per seed")
    parser.add_argument("--epochs", type=int, default=30)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    minari_root = out.resolve() / "minari"  # this run's datasets, rewritten by every run
    shutil.rmtree(minari_root, ignore_errors=True)
    os.environ["MINARI_DATASETS_PATH"] = str(minari_root)
    protocol = DrivingProtocol(augment=AugmentConfig(views=args.views), epochs=args.epochs)
    results = {}
    for seed in args.seeds:
        t0 = time.perf_counter()
        name = args.route.replace(" ", "_").replace(",", "")
        results[str(seed)] = run_seed(args.route, args.cars, protocol, seed,
                                      f"nerfcity/{name}-traffic{args.cars}-s{seed}-v0")
        print(f"seed {seed} ({time.perf_counter() - t0:.0f} s): " + "; ".join(
            f"{k}: {v['collisions']:.0f} collisions, {v['interventions']:.0f} interventions"
            for k, v in results[str(seed)].items()), flush=True)
    picture(out / "traffic.png", args.route, args.cars, args.seeds[0])
    atomic_write_bytes(out / "traffic.json", json.dumps({"args": vars(args), "results": results}, indent=1).encode())
    text = markdown(results, args)
    atomic_write_bytes(out / "traffic.md", text.encode())
    print(text)


if __name__ == "__main__":
    main()
