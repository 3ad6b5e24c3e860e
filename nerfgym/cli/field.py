"""``nerfgym fit``, ``eval`` and ``render``: fit a radiance field to aerial images, score it, render it.

``fit`` reads an aerial ``transforms.json`` and a ``FieldConfig`` from the flags and writes a run folder
(:class:`nerfgym.field.trainer.Trainer`); ``eval`` reads a run folder and prints its metrics as JSON
(:func:`nerfgym.field.evaluate.evaluate`, which also writes ``metrics.json``); ``render`` reads a run folder and a
``transforms.json`` of poses and writes ``images/`` and 16-bit ``depth/`` PNGs.
"""

from __future__ import annotations

import argparse

from nerfgym.cli.args import (
    CommandParser,
    add_config_args,
    config_from_args,
    natural,
    nonnegative_float,
    positive_int,
)


def add_fit(sub: argparse._SubParsersAction) -> None:
    """The ``fit`` subcommand's parser."""
    from nerfgym.field.config import FieldConfig
    from nerfgym.field.tiles import EXECUTORS

    parser = sub.add_parser("fit", help="fit a radiance field to an aerial transforms.json dataset",
                            description="Fit a field to DATASET (a transforms.json or its folder) into RUN; rerun "
                                        "the same command to resume from the last checkpoint.",
                            configure=configure_fit)
    parser.add_argument("dataset")
    parser.add_argument("--out", required=True, help="run folder (checkpoint, history, metrics)")
    parser.add_argument("--roads", help="road network JSON for the road prior (default: DATASET/road_network.json)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--seed", type=natural, default=0,
                        help="seed of ray sampling, jitter and initialisation (default: 0)")
    tiles = parser.add_argument_group("tiles", "a town larger than one fit: fit it as overlapping tiles, each on the "
                                      "views that see it, stitched into one field (RUN/tiles.json, RUN/tile_K/)")
    tiles.add_argument("--tiles", type=positive_int, default=1, help="tiles to cut the scene box into (default: 1, "
                       "one fit)")
    tiles.add_argument("--tile-overlap", type=nonnegative_float, default=None, metavar="M",
                       help="metres each tile is fitted beyond its core on every side (default: the scene box's "
                            "height)")
    tiles.add_argument("--executor", choices=EXECUTORS, default="sequential",
                       help="fit the tiles one after another (default) or as Ray tasks (needs Ray: the rllib extra)")
    tiles.add_argument("--ray-address", default=None, help="a running Ray cluster's address (default: a local "
                       "cluster over this machine's cores); its workers must see DATASET and RUN at the same paths")
    add_config_args(parser, FieldConfig)
    parser.set_defaults(func=run_fit)


def configure_fit(parser: CommandParser, args: argparse.Namespace) -> None:
    """``args.field_config`` from the flags."""
    from nerfgym.field.config import FieldConfig

    args.field_config = config_from_args(parser, FieldConfig, args)


def run_fit(args: argparse.Namespace) -> None:
    from nerfgym.field.evaluate import evaluate
    from nerfgym.field.tiled_fit import fit_tiles
    from nerfgym.field.trainer import Trainer

    if args.tiles > 1:
        spec = fit_tiles(args.dataset, args.out, args.field_config, args.tiles, args.tile_overlap, args.roads,
                         args.seed, args.executor, args.ray_address, progress=not args.quiet)
        trainer = Trainer.from_run(args.out)
        print(f"fitted {len(spec['tiles'])} tiles ({spec['overlap']:.2f} m overlap) and stitched them: "
              + ", ".join(f"{t['run']} {t['steps']} steps in {t['seconds']:.0f} s" for t in spec["tiles"]))
    else:
        trainer = Trainer(args.dataset, args.out, args.field_config, roads=args.roads, seed=args.seed)
        for note in trainer.notes:
            print(f"nerfgym fit: {note}")
        if trainer.resume():
            print(f"resuming {args.out} at step {trainer.step} ({trainer.elapsed:.0f} s)")
        trainer.run(progress=not args.quiet)
    metrics = evaluate(args.out, trainer=trainer)
    held = metrics["aerial_holdout"]
    print(f"fit {args.out}: {trainer.step} steps in {trainer.elapsed:.0f} s at scene scale {trainer.scale:g}, "
          f"held-out aerial PSNR {held['psnr']:.2f} dB, {held['psnr_seen']:.2f} dB over the {held['seen_share']:.0%} "
          "of their pixels a training view sees (metrics.json)")
    if trainer.pose_refine:
        poses = metrics.get("poses")
        print("refined the poses" + (
            f": error {100 * poses['before']['position_m']:.1f} cm, {poses['before']['rotation_deg']:.2f} deg before; "
            f"{100 * poses['after']['position_m']:.1f} cm, {poses['after']['rotation_deg']:.2f} deg after"
            if poses else " (no true poses to measure them against)"))


def add_eval(sub: argparse._SubParsersAction) -> None:
    """The ``eval`` subcommand's parser."""
    parser = sub.add_parser("eval", help="held-out aerial and street-level metrics of a fitted field",
                            description="Held-out aerial PSNR/SSIM, and street views against the ground capture: "
                                        "PSNR, SSIM and depth error overall and per semantic class (sky, road, "
                                        "sidewalk, vegetation, house, pole), and the cross-domain retrieval error.")
    parser.add_argument("run")
    parser.add_argument("--ground", help="car-camera dataset with reference images (default: the aerial dataset's "
                                         "sibling ground/)")
    parser.add_argument("--views", type=positive_int, default=50, help="street views to evaluate (default: 50)")
    parser.add_argument("--aerial", help="another aerial dataset of the same town (another flight plan's) whose "
                                         "held-out views are scored too, as metrics.aerial_other")
    parser.set_defaults(func=run_eval)


def run_eval(args: argparse.Namespace) -> None:
    import json

    from nerfgym.field.evaluate import evaluate

    print(json.dumps(evaluate(args.run, ground=args.ground, n_street=args.views, other_aerial=args.aerial),
                     indent=2))


def add_render(sub: argparse._SubParsersAction) -> None:
    """The ``render`` subcommand's parser."""
    parser = sub.add_parser("render", help="render a fitted field at the poses of a transforms.json")
    parser.add_argument("run")
    parser.add_argument("--poses", required=True, help="transforms.json whose poses and intrinsics to render")
    parser.add_argument("--out", required=True, help="output folder (images/, depth/)")
    parser.set_defaults(func=run_render)


def run_render(args: argparse.Namespace) -> None:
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
