"""The ``nerfgym`` command line: one entry point, a subcommand per stage."""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields
from itertools import pairwise

from nerfgym.errors import NerfgymError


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
        kind = {"int": int, "float": float, "str": str}[str(f.type)]
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=f.default, dest=f.name,
                            help=f"{docs.get(f.name, '')} (default: {f.default})")


def _town(args: argparse.Namespace) -> None:
    from nerfgym.capture import CaptureConfig, capture_town
    from nerfgym.town import TownConfig

    town_cfg = TownConfig(**{f.name: getattr(args, f.name) for f in fields(TownConfig)})
    capture_cfg = CaptureConfig(**{f.name: getattr(args, f"capture_{f.name}" if f.name == "seed" else f.name)
                                   for f in fields(CaptureConfig)})
    times = capture_town(args.out, town_cfg, capture_cfg, progress=not args.quiet)
    print(f"wrote {args.out}: " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items())
          + f" (total {sum(times.values()):.1f} s)")


def build_parser() -> argparse.ArgumentParser:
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
