"""``nerfgym collect``: record the expert's demos (and perturbation views) in ``NerfCity-v0``.

Reads a scene folder (default: the town shipped with nerfgym), a route and an ``AugmentConfig`` from the flags;
writes one ``.npz`` dataset (:func:`nerfgym.agents.demos.save_dataset`) or a local Minari dataset and one of the
perturbation views (:func:`nerfgym.agents.minari_io.save_minari`).
"""

from __future__ import annotations

import argparse

from nerfgym.cli.args import CommandParser, add_config_args, config_from_args, natural, nonnegative_float, positive_int
from nerfgym.envs.config import RENDERER_ALIASES, RENDERERS
from nerfgym.errors import ConfigError


def add_collect(sub: argparse._SubParsersAction) -> None:
    """The ``collect`` subcommand's parser."""
    from nerfgym.agents.augment import AugmentConfig

    parser = sub.add_parser("collect", help="record expert demos (and perturbation views) in NerfCity-v0",
                            description="Drive the pure-pursuit expert along a route and record (image, expert "
                                        "action) pairs; --perturbations N adds N off-path views labelled with "
                                        "recovery steering (Algorithm 2). Writes one dataset file (.npz), or "
                                        "a local Minari dataset (and one of the perturbation views).",
                            configure=configure_collect)
    parser.add_argument("--format", choices=("npz", "minari"), default="npz",
                        help="npz: one file (--out); minari: a local Minari dataset (--dataset-id), needs the "
                             "minari extra (default: npz)")
    parser.add_argument("--out", default=None, help="dataset file to write (.npz)")
    parser.add_argument("--dataset-id", default=None, dest="dataset_id",
                        help="Minari dataset id, e.g. nerfcity/loop-expert-v0; perturbation views go to "
                             "nerfcity/loop-expert-perturbations-v0")
    parser.add_argument("--scene", default=None, help="scene folder (default: the town shipped with nerfgym)")
    parser.add_argument("--route", default="loop", help="named route (loop, outer, zigzag) (default: loop)")
    parser.add_argument("--renderer", default="surface", choices=(*RENDERERS, *RENDERER_ALIASES))
    parser.add_argument("--traffic", type=natural, default=0, help="other cars on the roads (default: 0)")
    parser.add_argument("--episodes", type=positive_int, default=3, help="expert episodes (default: 3)")
    parser.add_argument("--noise", type=nonnegative_float, default=0.1,
                        help="std of the steering noise executed while the clean label is recorded (default: 0.1)")
    parser.add_argument("--wander", type=nonnegative_float, default=0.0,
                        help="std [m] of a human driver's slow lateral drift, which the driver corrects; the label "
                             "stays the expert's (default: 0; nerfgym reproduce's human-like demos use 0.05 and "
                             "--noise 0)")
    parser.add_argument("--perturbations", type=natural, default=0, help="perturbation views to add (default: 0)")
    add_config_args(parser, AugmentConfig, skip=("views",))
    parser.add_argument("--seed", type=natural, default=0)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_collect)


def configure_collect(parser: CommandParser, args: argparse.Namespace) -> None:
    """``args.augment_config`` from the flags: None without ``--perturbations``, whose flags are checked even then."""
    from nerfgym.agents.augment import AugmentConfig

    augment = config_from_args(parser, AugmentConfig, args, views=args.perturbations or AugmentConfig.views)
    args.augment_config = augment if args.perturbations else None


def run_collect(args: argparse.Namespace) -> None:
    import gymnasium as gym
    import numpy as np

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.agents.augment import augmentation_views
    from nerfgym.agents.demos import collect_rollouts, demo_arrays, save_dataset

    if (args.format == "npz") != (args.dataset_id is None) or (args.format == "npz") != (args.out is not None):
        raise ConfigError("--format npz needs --out FILE.npz, --format minari needs --dataset-id "
                          f"NAMESPACE/NAME-vN (got --out {args.out}, --dataset-id {args.dataset_id})")
    if args.format == "minari":
        from nerfgym.agents.minari_io import new_dataset_ids, perturbation_rollouts, save_minari

        new_dataset_ids(args.dataset_id, bool(args.perturbations))  # before driving: a bad id fails at once
    env = gym.make("NerfCity-v0", scene=args.scene, route=args.route, renderer=args.renderer, traffic=args.traffic)
    rollouts = collect_rollouts(env, args.episodes, seed=args.seed, noise=args.noise, wander=args.wander,
                                progress=not args.quiet)
    augment = args.augment_config
    env_config = env.unwrapped.config.to_dict()  # type: ignore[attr-defined]
    config = {"env": env_config, "episodes": args.episodes, "noise": args.noise, "wander": args.wander,
              "seed": args.seed, "augment": augment.to_dict() if augment else None}
    if args.format == "minari":
        ids = save_minari(args.dataset_id, env, rollouts, config,
                          perturbation_rollouts(env, augment, args.seed) if augment else None)
        where = "Minari dataset " + " and ".join(ids)
    else:
        data = demo_arrays(rollouts)
        if augment:
            aug = augmentation_views(env, augment, args.seed)
            aug["episodes"] = np.full(len(aug["images"]), -1)  # -1: a perturbation view, not from an episode
            data = {k: np.concatenate([data[k], aug[k]]) for k in data}
        save_dataset(args.out, data, config)
        where = args.out
    steps = sum(len(r.labels) for r in rollouts)
    print(f"wrote {where}: {steps} images from {args.episodes} expert episodes, "
          f"{augment.views if augment else 0} perturbation views")
