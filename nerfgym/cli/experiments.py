"""``nerfgym reproduce``, ``compare`` and ``table``: the paper's experiments, and reading their runs.

``reproduce`` reads a protocol (``--tiny``, ``--quick`` or the full one, and the flags that change it) and writes
a report folder (:func:`nerfgym.experiments.reproduce`: stage records, ``report.md``, ``results.json``);
``compare`` reads two report folders and prints whether they are the same measurement
(:func:`nerfgym.experiments.compare.compare`, exit code 1 if any cell differs); ``table`` reads one folder's stage
records and prints Table II over seeds (:func:`nerfgym.experiments.table_ii.print_table`). The last two write
nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nerfgym.agents.expert import EXPERTS
from nerfgym.cli.args import natural, positive_int, scene_scale
from nerfgym.errors import ConfigError


def add_reproduce(sub: argparse._SubParsersAction) -> None:
    """The ``reproduce`` subcommand's parser."""
    parser = sub.add_parser("reproduce", help="the paper's two tables in the reference town, end to end",
                            description="Build and capture the three scenarios, fit and bake the fields, make the "
                                        "data, train every method, deploy each in the reference town and write "
                                        "OUT/report.md and OUT/results.json. Finished stages are cached in OUT: "
                                        "rerun the same command to resume.")
    parser.add_argument("--out", required=True, help="report folder")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", dest="mode", action="store_const", const="quick",
                      help="small budgets (about 15 minutes on 2 cores)")
    mode.add_argument("--tiny", dest="mode", action="store_const", const="tiny",
                      help="a toy configuration of the whole protocol (tests; minutes)")
    parser.set_defaults(mode="full")
    parser.add_argument("--seed", type=natural, default=0,
                        help="seed of the experiments: demos, perturbation views, training, deployment (default: 0)")
    parser.add_argument("--seeds", type=positive_int, default=None,
                        help="runs of every experiment, with seeds SEED, SEED + 1, ... (default: 3, 2 with --quick, "
                             "1 with --tiny)")
    parser.add_argument("--workers", type=positive_int, default=None,
                        help="processes the experiments run in, one thread each (default: one per core); the "
                             "numbers do not depend on it")
    parser.add_argument("--ideal-car", action="store_true", dest="ideal_car",
                        help="deploy the simulator's perfect car, without the real car's latency, steering and "
                             "speed errors and camera effects (nerfgym.envs.realcar.RealCar)")
    parser.add_argument("--dagger-iterations", type=natural, default=None, dest="dagger_iterations",
                        help="DAgger iterations of Table II's DAgger rows; 0: no DAgger rows (default: the "
                             "protocol's, 4, 3 with --quick, 1 with --tiny)")
    parser.add_argument("--expert", choices=sorted(EXPERTS), default="old",
                        help="the expert of the demos, the DAgger labels and its own row: pure pursuit from where "
                             "the car is (old, the default), or from where it will be when its command lands "
                             "(nerfgym.agents.expert.ExpertConfig.anticipating)")
    parser.add_argument("--world-seed", type=natural, default=0, dest="world_seed",
                        help="seed of the world: the towns' layouts and captures, and the fields' fits (default: 0)")
    parser.add_argument("--scale", type=scene_scale, default=None,
                        help="size of the reference towns built: 1 the paper's 1/10-scale town, 10 full size (with "
                             "a passenger car); every other length follows it (default: 1; with --aerial the "
                             "capture's roads give it)")
    parser.add_argument("--car", default=None,
                        help="the towns' car: racecar, passenger, or NAME@K (K times larger), e.g. racecar@10 at "
                             "--scale 10 (default: the scale's, the passenger car from scale 3)")
    parser.add_argument("--only", choices=("town", "field", "driving", "localization"), default=None,
                        help="run these stages and what they need (cached stages are read, so a killed run "
                             "resumes), skip the rest and the report; e.g. --only driving --route loop --seed 1")
    parser.add_argument("--rerun", action="store_true",
                        help="with --only: run its stages even if cached (fields fitted afresh), e.g. after a change "
                             "of code (a stage is cached by its protocol fields, not the code)")
    parser.add_argument("--aerial", default=None,
                        help="your own capture: the aerial transforms.json (or its folder) instead of the generated "
                             "towns")
    parser.add_argument("--roads", default=None, help="your road network (default: road_network.json beside --aerial)")
    parser.add_argument("--route", action="append", default=None,
                        help="a trajectory: a named route or intersections separated by spaces, e.g. '0,0 1,0 1,1' "
                             "(repeat for more; default: loop, outer, zigzag)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bars (the log still goes to OUT/reproduce.log)")
    parser.set_defaults(func=run_reproduce)


def reproduce_protocol(args: argparse.Namespace):
    """The ``Protocol`` that ``nerfgym reproduce``'s arguments ask for."""
    import dataclasses

    from nerfgym.envs.realcar import RealCar
    from nerfgym.experiments import Protocol

    protocol = {"quick": Protocol.quick, "full": Protocol.full, "tiny": Protocol.tiny}[args.mode]()
    if (args.scale is not None or args.car is not None) and args.aerial is not None:
        raise ConfigError("reproduce: --scale and --car build reference towns of that size and car; with --aerial "
                          "the scale is your capture's own (its roads' lane width): drop them")
    protocol = dataclasses.replace(protocol, world_seed=args.world_seed, seed=args.seed,
                                   scale=1.0 if args.scale is None else args.scale, car=args.car)
    if args.route:
        protocol = protocol.with_routes(tuple(args.route))
    if args.seeds is not None:
        protocol = dataclasses.replace(protocol, seeds=args.seeds)
    driving = protocol.driving
    if args.ideal_car:
        driving = dataclasses.replace(driving, car=RealCar.ideal())
    if args.dagger_iterations is not None:
        driving = dataclasses.replace(driving, dagger=dataclasses.replace(driving.dagger,
                                                                          iterations=args.dagger_iterations))
    return dataclasses.replace(protocol, driving=dataclasses.replace(driving, expert=EXPERTS[args.expert]))


def run_reproduce(args: argparse.Namespace) -> None:
    import json

    from nerfgym.experiments import reproduce

    protocol = reproduce_protocol(args)
    command = "nerfgym " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["reproduce"] else "nerfgym reproduce"
    results = reproduce(args.out, protocol, quiet=args.quiet, command=command, aerial=args.aerial, roads=args.roads,
                        only=args.only, workers=args.workers, rerun=args.rerun)
    if args.only:
        for name, result in results["stages"].items():  # a table's rows, a field's metrics, a town's timings
            print(f"{name}: " + json.dumps(result.get("table", result.get("metrics", result.get("seconds")))))
        print(f"stage records in {args.out}/stages/ (no report: --only)")
    else:
        print(f"wrote {args.out}/report.md and results.json in {results['wall_seconds'] / 60:.1f} min")


def add_compare(sub: argparse._SubParsersAction) -> None:
    """The ``compare`` subcommand's parser."""
    parser = sub.add_parser("compare", help="are two reproduce runs the same measurement? (exit code 1 if not)",
                            description="Compare two nerfgym reproduce runs cell by cell: every seed's Table I, "
                                        "Table II and sanity figures and every field's quality figures (their "
                                        "results.json), or with --stages every number of the stage records both "
                                        "folders hold. Prints the cells compared, how many differ and the largest "
                                        "difference per metric; exits with 1 if any cell differs.")
    parser.add_argument("run_a", metavar="RUN_A", type=Path, help="a report folder, or its results.json")
    parser.add_argument("run_b", metavar="RUN_B", type=Path, help="the other")
    parser.add_argument("--stages", action="store_true",
                        help="compare the stage records (OUT/stages/*.json) both folders hold, times left out, "
                             "instead of results.json: for runs made by different invocations (--only, --seeds)")
    parser.set_defaults(func=run_compare)


def run_compare(args: argparse.Namespace) -> int:
    from nerfgym.experiments.compare import compare

    return compare(args.run_a, args.run_b, stages=args.stages)


def add_table(sub: argparse._SubParsersAction) -> None:
    """The ``table`` subcommand's parser."""
    parser = sub.add_parser("table", help="Tables I and II over seeds from a run folder's stage records",
                            description="Print Table I from RUN's localization stage records and Table II from its "
                                        "driving stage records (RUN/stages/), every seed's rows aggregated as the "
                                        "report does, with the paper's claims decided over the paired runs; works "
                                        "on a nerfgym reproduce --only driving or --only localization folder, "
                                        "which has no report.")
    parser.add_argument("run", metavar="RUN", type=Path, help="a nerfgym reproduce folder")
    parser.add_argument("--yaw-split", action="store_true", dest="yaw_split",
                        help="add where the yaw error comes from: the in-lane steps against the excursions the "
                             "safety driver ends")
    parser.set_defaults(func=run_table)


def run_table(args: argparse.Namespace) -> None:
    from nerfgym.experiments.table_i import print_table_i
    from nerfgym.experiments.table_ii import print_table

    table_i = print_table_i(args.run)
    if table_i:
        print()
    if not print_table(args.run, yaw_split=args.yaw_split, missing_ok=table_i):
        print(f"reproduce: nerfgym table {args.run}")
