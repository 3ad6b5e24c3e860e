"""``nerfgym bake``: freeze a fitted field into a scene folder that ``NerfCity-v0`` drives.

Reads a run folder and a ``SurfaceBakeConfig`` from the flags; writes the scene folder OUT (the surface and the
volumetric bake, beside the road network and the town's layout) through :func:`nerfgym.bake.bake_run`.
"""

from __future__ import annotations

import argparse
import time

from nerfgym.cli.args import CommandParser, add_config_args, config_from_args


def add_bake(sub: argparse._SubParsersAction) -> None:
    """The ``bake`` subcommand's parser."""
    from nerfgym.bake import SurfaceBakeConfig

    parser = sub.add_parser("bake", help="freeze a fitted field into a scene folder for NerfCity-v0",
                            description="Bake RUN's field (its moving-average weights) into OUT/surface.npz (opaque "
                                        "surfaces, the env's renderer='surface') and OUT/volumetric.npz ("
                                        "renderer='volumetric'), beside the road network and town layout it was "
                                        "fitted for.",
                            configure=configure_bake)
    parser.add_argument("run")
    parser.add_argument("--out", required=True, help="scene folder")
    parser.add_argument("--roads", default=None, help="road network JSON for the scene (nerfgym roads writes one), "
                        "for a run fitted without one (default: the run's)")
    add_config_args(parser, SurfaceBakeConfig)
    parser.set_defaults(func=run_bake)


def configure_bake(parser: CommandParser, args: argparse.Namespace) -> None:
    """``args.bake_config`` from the flags."""
    from nerfgym.bake import SurfaceBakeConfig

    args.bake_config = config_from_args(parser, SurfaceBakeConfig, args)


def run_bake(args: argparse.Namespace) -> None:
    from pathlib import Path

    from nerfgym.bake import bake_run
    from nerfgym.scene_folder import SURFACE_FILE, VOLUMETRIC_FILE

    t0 = time.perf_counter()
    _, surface = bake_run(args.run, args.out, args.bake_config, args.roads)
    mb = {name: (Path(args.out) / name).stat().st_size / 1e6 for name in (VOLUMETRIC_FILE, SURFACE_FILE)}
    assert surface is not None
    opts = surface.config["surface"]
    print(f"baked {args.run} into {args.out} in {time.perf_counter() - t0:.0f} s: {SURFACE_FILE} "
          f"({mb[SURFACE_FILE]:.1f} MB, {opts['surface_cells']} surface cells, {opts['floaters_removed']} floater "
          f"cells removed, {opts['cells_filled']} filled under roofs) and {VOLUMETRIC_FILE} "
          f"({mb[VOLUMETRIC_FILE]:.1f} MB); "
          f"gym.make('NerfCity-v0', scene={str(args.out)!r}) drives it")
