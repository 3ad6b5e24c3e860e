"""The ``nerfgym`` command line: one entry point, a subcommand per stage."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import fields
from itertools import pairwise

from nerfgym.envs.config import RENDERERS
from nerfgym.errors import ConfigError, NerfgymError


def _add_dataclass_args(parser: argparse.ArgumentParser, cls: type, skip: tuple[str, ...] = ()) -> None:
    """One ``--field-name`` option per dataclass field, with the field's docstring as help."""
    import ast
    import inspect

    docs: dict[str, str] = {}
    body = ast.parse(inspect.getsource(cls)).body[0].body  # type: ignore[attr-defined]
    for a, b in pairwise(body):
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
            docs[a.target.id] = str(b.value.value)  # type: ignore[union-attr]
    for f in fields(cls):
        if f.name in skip:
            continue
        flag, doc = f"--{f.name.replace('_', '-')}", f"{docs.get(f.name, '')} (default: {f.default})"
        kind = str(f.type)
        if kind == "bool":
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default, dest=f.name, help=doc)
        elif kind.startswith("tuple["):
            item = float if "float" in kind else int
            nargs: int | str = "+" if "..." in kind else kind.count(",") + 1
            parser.add_argument(flag, type=item, nargs=nargs, default=f.default, dest=f.name, help=doc)
        else:
            parser.add_argument(flag, type={"int": int, "float": float, "str": str}[kind], default=f.default,
                                dest=f.name, help=doc)


def _config(cls: type, args: argparse.Namespace):
    return cls(**{f.name: tuple(v) if isinstance(v := getattr(args, f.name), list) else v for f in fields(cls)})


def _town(args: argparse.Namespace) -> None:
    from nerfgym.capture import CaptureConfig, capture_town
    from nerfgym.town import TownConfig

    town_cfg = TownConfig(**{f.name: getattr(args, f.name) for f in fields(TownConfig)})
    capture_cfg = CaptureConfig(**{f.name: getattr(args, f"capture_{f.name}" if f.name == "seed" else f.name)
                                   for f in fields(CaptureConfig)})
    times = capture_town(args.out, town_cfg, capture_cfg, progress=not args.quiet)
    print(f"wrote {args.out}: " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items())
          + f" (total {sum(times.values()):.1f} s)")


def _fit(args: argparse.Namespace) -> None:
    from nerfgym.field.config import FieldConfig
    from nerfgym.field.evaluate import evaluate
    from nerfgym.field.trainer import Trainer

    trainer = Trainer(args.dataset, args.out, _config(FieldConfig, args), roads=args.roads)
    if trainer.resume():
        print(f"resuming {args.out} at step {trainer.step} ({trainer.elapsed:.0f} s)")
    trainer.run(progress=not args.quiet)
    metrics = evaluate(args.out, trainer=trainer)
    print(f"fit {args.out}: {trainer.step} steps in {trainer.elapsed:.0f} s, held-out aerial PSNR "
          f"{metrics['aerial_holdout']['psnr']:.2f} dB (metrics.json)")


def _eval(args: argparse.Namespace) -> None:
    import json

    from nerfgym.field.evaluate import evaluate

    print(json.dumps(evaluate(args.run, ground=args.ground, n_street=args.views,
                                       other_aerial=args.aerial), indent=2))


def _render(args: argparse.Namespace) -> None:
    from pathlib import Path

    from nerfgym.data.transforms import load_transforms
    from nerfgym.field.backend import render_image
    from nerfgym.field.run import load_field
    from nerfgym.io import depth_to_png16, write_png

    field = load_field(args.run).field
    poses = load_transforms(args.poses)
    out = Path(args.out)
    for i in range(len(poses)):
        rgb, depth, _ = render_image(field, poses.c2w[i], poses.camera(i))
        write_png(out / "images" / f"frame_{i:05d}.png", (rgb * 255 + 0.5).astype("uint8"))
        write_png(out / "depth" / f"frame_{i:05d}.png", depth_to_png16(depth))
    print(f"rendered {len(poses)} views into {out}")


def _bake(args: argparse.Namespace) -> None:
    from pathlib import Path

    from nerfgym.field.bake import BAKED_FILE, SURFACE_FILE, SurfaceBakeConfig, bake_run

    t0 = time.perf_counter()
    baked, surface = bake_run(args.run, args.out, _config(SurfaceBakeConfig, args))
    mb = {name: (Path(args.out) / name).stat().st_size / 1e6 for name in (BAKED_FILE, SURFACE_FILE)}
    assert surface is not None
    opts = surface.config["surface"]
    print(f"baked {args.run} into {args.out} in {time.perf_counter() - t0:.0f} s: {SURFACE_FILE} "
          f"({mb[SURFACE_FILE]:.1f} MB, {opts['surface_cells']} surface cells, {opts['floaters_removed']} floater "
          f"cells removed, {opts['cells_filled']} filled under roofs) and {BAKED_FILE} (volumetric, "
          f"{mb[BAKED_FILE]:.1f} MB); "
          f"gym.make('NerfCity-v0', scene={str(args.out)!r}) drives it")


def _collect(args: argparse.Namespace) -> None:
    import gymnasium as gym
    import numpy as np

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.agents.augment import AugmentConfig, augmentation_views
    from nerfgym.agents.demos import collect_rollouts, demo_arrays, save_dataset

    if (args.format == "npz") != (args.dataset_id is None) or (args.format == "npz") != (args.out is not None):
        raise ConfigError("--format npz needs --out FILE.npz, --format minari needs --dataset-id "
                          f"NAMESPACE/NAME-vN (got --out {args.out}, --dataset-id {args.dataset_id})")
    if args.format == "minari":
        from nerfgym.agents.minari_io import new_dataset_ids, perturbation_rollouts, save_minari

        new_dataset_ids(args.dataset_id, bool(args.perturbations))  # before driving: a bad id fails at once
    env = gym.make("NerfCity-v0", scene=args.scene, route=args.route, renderer=args.renderer)
    rollouts = collect_rollouts(env, args.episodes, seed=args.seed, noise=args.noise, wander=args.wander,
                                progress=not args.quiet)
    augment = None
    if args.perturbations:
        augment = AugmentConfig(**{f.name: getattr(args, f.name) for f in fields(AugmentConfig)
                                   if f.name not in ("views", "seed")}, views=args.perturbations, seed=args.seed)
    env_config = env.unwrapped.config.to_dict()  # type: ignore[attr-defined]
    config = {"env": env_config, "episodes": args.episodes, "noise": args.noise, "wander": args.wander,
              "seed": args.seed, "augment": augment.to_dict() if augment else None}
    if args.format == "minari":
        ids = save_minari(args.dataset_id, env, rollouts, config,
                          perturbation_rollouts(env, augment) if augment else None)
        where = "Minari dataset " + " and ".join(ids)
    else:
        data = demo_arrays(rollouts)
        if augment:
            aug = augmentation_views(env, augment)
            aug["episodes"] = np.full(len(aug["images"]), -1)  # -1: a perturbation view, not from an episode
            data = {k: np.concatenate([data[k], aug[k]]) for k in data}
        save_dataset(args.out, data, config)
        where = args.out
    steps = sum(len(r.labels) for r in rollouts)
    print(f"wrote {where}: {steps} images from {args.episodes} expert episodes, "
          f"{augment.views if augment else 0} perturbation views")


def _reproduce(args: argparse.Namespace) -> None:
    import dataclasses
    import json

    from nerfgym.envs.config import RealCar
    from nerfgym.experiments import Protocol, reproduce

    protocol = {"quick": Protocol.quick, "full": Protocol.full, "tiny": Protocol.tiny}[args.mode]()
    protocol = protocol.with_seeds(world=args.world_seed, experiments=args.seed)
    if args.route:
        protocol = protocol.with_routes(tuple(args.route))
    if args.seeds is not None:
        protocol = dataclasses.replace(protocol, seeds=args.seeds)
    if args.ideal_car:
        protocol = dataclasses.replace(protocol, driving=dataclasses.replace(protocol.driving, car=RealCar.ideal()))
    command = "nerfgym " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["reproduce"] else "nerfgym reproduce"
    results = reproduce(args.out, protocol, quiet=args.quiet, command=command, aerial=args.aerial, roads=args.roads,
                        only=args.only, workers=args.workers)
    if args.only:
        for name, result in results["stages"].items():  # a table's rows, a field's metrics, a town's timings
            print(f"{name}: " + json.dumps(result.get("table", result.get("metrics", result.get("seconds")))))
        print(f"stage records in {args.out}/stages/ (no report: --only)")
    else:
        print(f"wrote {args.out}/report.md and results.json in {results['wall_seconds'] / 60:.1f} min")


def build_parser() -> argparse.ArgumentParser:
    from nerfgym.agents.augment import AugmentConfig
    from nerfgym.capture import CaptureConfig
    from nerfgym.town import TownConfig

    parser = argparse.ArgumentParser(prog="nerfgym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    town = sub.add_parser("town", help="build a reference town and capture it from a drone and a car",
                          description="Lay out a procedural 1/10-scale town, then write its road network, "
                                      "scene, aerial and ground transforms.json datasets and previews to OUT.")
    town.add_argument("--out", required=True, help="output folder")
    town.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_dataclass_args(town, TownConfig)
    town.add_argument("--capture-seed", type=int, default=0, dest="capture_seed",
                      help="seed of the ground poses and the pose noise (default: 0)")
    _add_dataclass_args(town, CaptureConfig, skip=("seed",))
    town.set_defaults(func=_town)

    from nerfgym.field.bake import SurfaceBakeConfig
    from nerfgym.field.config import FieldConfig

    fit = sub.add_parser("fit", help="fit a radiance field to an aerial transforms.json dataset",
                         description="Fit a field to DATASET (a transforms.json or its folder) into RUN; rerun the "
                                     "same command to resume from the last checkpoint.")
    fit.add_argument("dataset")
    fit.add_argument("--out", required=True, help="run folder (checkpoint, history, metrics)")
    fit.add_argument("--roads", help="road network JSON for the road prior (default: DATASET/road_network.json)")
    fit.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_dataclass_args(fit, FieldConfig)
    fit.set_defaults(func=_fit)

    ev = sub.add_parser("eval", help="held-out aerial and street-level metrics of a fitted field",
                        description="Held-out aerial PSNR/SSIM, and street views against the ground capture: "
                                    "PSNR, SSIM and depth error overall and per semantic class (sky, road, "
                                    "sidewalk, vegetation, house, pole), and the cross-domain retrieval error.")
    ev.add_argument("run")
    ev.add_argument("--ground", help="car-camera dataset with reference images (default: the aerial dataset's "
                                     "sibling ground/)")
    ev.add_argument("--views", type=int, default=50, help="street views to evaluate (default: 50)")
    ev.add_argument("--aerial", help="another aerial dataset of the same town (another flight plan's) whose held-out "
                                     "views are scored too, as metrics.aerial_other")
    ev.set_defaults(func=_eval)

    render = sub.add_parser("render", help="render a fitted field at the poses of a transforms.json")
    render.add_argument("run")
    render.add_argument("--poses", required=True, help="transforms.json whose poses and intrinsics to render")
    render.add_argument("--out", required=True, help="output folder (images/, depth/)")
    render.set_defaults(func=_render)

    bake = sub.add_parser("bake", help="freeze a fitted field into a scene folder for NerfCity-v0",
                          description="Bake RUN's field (its moving-average weights) into OUT/surface.npz (opaque "
                                      "surfaces, the env's renderer='field') and OUT/baked.npz (volumetric, "
                                      "renderer='volumetric'), beside the road network and town layout it was "
                                      "fitted for.")
    bake.add_argument("run")
    bake.add_argument("--out", required=True, help="scene folder")
    _add_dataclass_args(bake, SurfaceBakeConfig)
    bake.set_defaults(func=_bake)

    collect = sub.add_parser("collect", help="record expert demos (and perturbation views) in NerfCity-v0",
                             description="Drive the pure-pursuit expert along a route and record (image, expert "
                                         "action) pairs; --perturbations N adds N off-path views labelled with "
                                         "recovery steering (Algorithm 2). Writes one dataset file (.npz), or "
                                         "a local Minari dataset (and one of the perturbation views).")
    collect.add_argument("--format", choices=("npz", "minari"), default="npz",
                         help="npz: one file (--out); minari: a local Minari dataset (--dataset-id), needs the "
                              "minari extra (default: npz)")
    collect.add_argument("--out", default=None, help="dataset file to write (.npz)")
    collect.add_argument("--dataset-id", default=None, dest="dataset_id",
                         help="Minari dataset id, e.g. nerfcity/loop-expert-v0; perturbation views go to "
                              "nerfcity/loop-expert-perturbations-v0")
    collect.add_argument("--scene", default=None, help="scene folder (default: the town shipped with nerfgym)")
    collect.add_argument("--route", default="loop", help="named route (loop, outer, zigzag) (default: loop)")
    collect.add_argument("--renderer", default="field", choices=RENDERERS)
    collect.add_argument("--episodes", type=int, default=3, help="expert episodes (default: 3)")
    collect.add_argument("--noise", type=float, default=0.1,
                         help="std of the steering noise executed while the clean label is recorded (default: 0.1)")
    collect.add_argument("--wander", type=float, default=0.0,
                         help="std [m] of a human driver's slow lateral drift, which the driver corrects; the label "
                              "stays the expert's (default: 0; nerfgym reproduce's human-like demos use 0.05 and "
                              "--noise 0)")
    collect.add_argument("--perturbations", type=int, default=0, help="perturbation views to add (default: 0)")
    _add_dataclass_args(collect, AugmentConfig, skip=("views", "seed"))
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument("--quiet", action="store_true", help="no progress bar")
    collect.set_defaults(func=_collect)

    rep = sub.add_parser("reproduce", help="the paper's two tables in the reference town, end to end",
                         description="Build and capture the three scenarios, fit and bake the fields, make the "
                                     "data, train every method, deploy each in the reference town and write "
                                     "OUT/report.md and OUT/results.json. Finished stages are cached in OUT: "
                                     "rerun the same command to resume.")
    rep.add_argument("--out", required=True, help="report folder")
    mode = rep.add_mutually_exclusive_group()
    mode.add_argument("--quick", dest="mode", action="store_const", const="quick",
                      help="small budgets (about 15 minutes on 2 cores)")
    mode.add_argument("--tiny", dest="mode", action="store_const", const="tiny",
                      help="a toy configuration of the whole protocol (tests; minutes)")
    rep.set_defaults(mode="full")
    rep.add_argument("--seed", type=int, default=0,
                     help="seed of the experiments: demos, perturbation views, training, deployment (default: 0)")
    rep.add_argument("--seeds", type=int, default=None,
                     help="runs of every experiment, with seeds SEED, SEED + 1, ... (default: 3, 2 with --quick, 1 "
                          "with --tiny)")
    rep.add_argument("--workers", type=int, default=None,
                     help="processes the experiments run in, one thread each (default: one per core); the numbers "
                          "do not depend on it")
    rep.add_argument("--ideal-car", action="store_true", dest="ideal_car",
                     help="deploy the simulator's perfect car, without the real car's latency, steering and speed "
                          "errors and camera effects (nerfgym.envs.config.RealCar)")
    rep.add_argument("--world-seed", type=int, default=0, dest="world_seed",
                     help="seed of the world: the towns' layouts and the fields' fits (default: 0)")
    rep.add_argument("--only", choices=("town", "field", "driving", "localization"), default=None,
                     help="rerun these stages even if cached, run what they need (cached stages are read), skip the "
                          "rest and the report; e.g. --only driving --route loop --seed 1")
    rep.add_argument("--aerial", default=None,
                     help="your own capture: the aerial transforms.json (or its folder) instead of the generated towns")
    rep.add_argument("--roads", default=None, help="your road network (default: road_network.json beside --aerial)")
    rep.add_argument("--route", action="append", default=None,
                     help="a trajectory: a named route or intersections separated by spaces, e.g. '0,0 1,0 1,1' "
                          "(repeat for more; default: loop, outer, zigzag)")
    rep.add_argument("--quiet", action="store_true", help="no progress bars (the log still goes to OUT/reproduce.log)")
    rep.set_defaults(func=_reproduce)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except NerfgymError as e:
        print(f"nerfgym {args.command}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
