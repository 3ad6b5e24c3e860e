"""Time to the same held-out PSNR: the default voxel backend against the paper's hash grid in plain torch.

Both fit the default town's 100 aerial images (256x192) in this run. The hash grid trains for a
fixed budget; the PSNR it reaches is the target; then the voxel grid trains until it reaches
that PSNR. The ratio of the two training times (held-out evaluations left out) is the figure.

With ``--profile``: where the default fit's time goes instead. ``nerfgym fit``'s defaults run for ``--steps`` steps
(default: 300 into the finest grid) with a :class:`~nerfgym.field.profile.StepProfile`, which prints the
milliseconds per step of each part (ray sampling, the fused kernel, the gather of the vertices it touched, the
sparse optimiser with the lazy EMA, the grid's upkeep, the pose step, the rest of the field's step) per grid stage,
each part's share of the step, and the milliseconds of one held-out evaluation. ``--lever NAME=VALUE[,NAME=VALUE]``
(repeatable) profiles the same fit again with those FieldConfig fields changed, one lever at a time, and prints each
one's training time and held-out PSNR at the end against the default's, measured in the same run.

Run: python benchmarks/bench_field.py [--hashgrid-minutes 5] [--dataset runs/town1/aerial]
     python benchmarks/bench_field.py --profile [--steps 1200] [--dataset runs/town1/aerial] [--lever tv_colour=0]
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

from nerfgym.field.config import FieldConfig
from nerfgym.field.trainer import Trainer

COMMAND = "python benchmarks/bench_field.py"


def time_to(trainer: Trainer, target: float | None, minutes: float) -> tuple[float, float, int]:
    """Train until held-out PSNR >= target (None: for ``minutes`` of training); returns (seconds, psnr, steps)."""
    best = 0.0
    while trainer.elapsed - trainer.eval_seconds < minutes * 60 and trainer.step < trainer.config.max_steps:
        trainer.run(progress=False, stop_after=trainer.config.eval_every, save=False)
        best = trainer.history[-1]["holdout_psnr"] if trainer.history else 0.0
        if target is not None and best >= target:
            break
    return trainer.elapsed - trainer.eval_seconds, best, trainer.step


PARTS = ("sampling", "kernel", "gather", "optimiser", "upkeep", "poses", "other")


def lever(text: str) -> dict:
    """"name=value,name=value" -> FieldConfig overrides, each value parsed as ``nerfgym fit``'s flag for that field
    parses it (a tuple's values separated by spaces, a bool's true or false)."""
    from nerfgym.cli.args import add_config_args, flag

    fit = argparse.ArgumentParser(prog="--lever", add_help=False)
    add_config_args(fit, FieldConfig)
    names, tokens = [], []
    for part in text.split(","):
        name, _, value = part.partition("=")
        if not value:
            fit.error(f"expected NAME=VALUE, NAME a FieldConfig field; got {part!r}")
        names.append(name)
        if value.lower() in ("true", "false"):
            tokens.append(flag(name if value.lower() == "true" else f"no_{name}"))
        else:
            tokens += [flag(name), *value.split()]
    values = vars(fit.parse_args(tokens))
    return {name: tuple(values[name]) if isinstance(values[name], list) else values[name] for name in names}


def profile(dataset: str, out: Path, steps: int, overrides: dict) -> tuple[float, float]:
    """Print the fit's time per part of a step, per grid stage (the module's docstring), with ``overrides`` of
    ``nerfgym fit``'s defaults; returns (training seconds, held-out PSNR at the end)."""
    from nerfgym.field.profile import StepProfile

    config = replace(FieldConfig(), max_steps=steps, max_minutes=1e9, checkpoint_minutes=1e9, eval_every=10**9,
                     **overrides)
    trainer = Trainer(dataset, out, config)
    trainer.profile = prof = StepProfile()
    trainer.run(progress=False, save=False)
    print("| grid | steps | " + " | ".join(f"{p} [ms]" for p in PARTS) + " | step [ms] | kernel share | "
          "optimiser share | one evaluation [ms] |")
    print("|---" * (len(PARTS) + 6) + "|")
    for stage, steps_in in prof.steps.items():
        ms = {p: prof.ms_per_step(stage, p) for p in PARTS}
        inner = sum(ms[p] for p in ("kernel", "gather", "optimiser", "upkeep"))
        ms["other"] = prof.ms_per_step(stage, "step") - inner
        total = ms["sampling"] + prof.ms_per_step(stage, "step") + ms["poses"]
        evals = prof.calls[stage]["evaluation"]
        one_eval = f"{1e3 * prof.seconds[stage]['evaluation'] / evals:.0f}" if evals else "-"
        print(f"| {stage} | {steps_in} | " + " | ".join(f"{ms[p]:.1f}" for p in PARTS)
              + f" | {total:.1f} | {ms['kernel'] / total:.0%} | {ms['optimiser'] / total:.0%} | {one_eval} |")
    seconds = trainer.elapsed - trainer.eval_seconds
    return seconds, trainer.history[-1]["holdout_psnr"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", help="aerial dataset (default: build the default town in a temp folder)")
    parser.add_argument("--hashgrid-minutes", type=float, default=5.0)
    parser.add_argument("--profile", action="store_true", help="time each part of the default fit's step instead")
    parser.add_argument("--steps", type=int, help="--profile's steps (default: 300 into the finest grid)")
    parser.add_argument("--lever", action="append", default=[],
                        help="--profile again with these FieldConfig fields changed (NAME=VALUE[,NAME=VALUE])")
    args = parser.parse_args()
    levers = [lever(text) for text in args.lever]
    with tempfile.TemporaryDirectory() as tmp:
        dataset = args.dataset
        if dataset is None:
            from nerfgym.capture import CaptureConfig, capture_town
            from nerfgym.town import TownConfig

            capture_town(tmp, TownConfig(), CaptureConfig(), progress=False)
            dataset = str(Path(tmp) / "aerial")
        if args.profile:
            steps = args.steps or FieldConfig().upsample_steps[-1] + 300
            runs = {}
            for overrides in [{}, *levers]:
                name = ",".join(f"{k}={v}" for k, v in overrides.items()) or "default"
                print(f"\n{name}:")
                runs[name] = profile(dataset, Path(tmp) / f"profile{len(runs)}", steps, overrides)
            print(f"\n| fit ({steps} steps) | training [s] | against the default | held-out PSNR [dB] |")
            print("|---|---|---|---|")
            for name, (seconds, value) in runs.items():
                print(f"| {name} | {seconds:.0f} | {seconds / runs['default'][0]:.2f}x | {value:.2f} |")
            print(f"reproduce: {COMMAND} --profile --steps {steps}" + "".join(
                f" --lever '{text}'" for text in args.lever))
            return
        # 4 held-out views: the hash grid renders them slowly, and evaluations are left out of the times
        budget = dict(max_minutes=60.0, max_steps=100000, checkpoint_minutes=1e9, holdout_every=25)
        hg = Trainer(dataset, Path(tmp) / "hashgrid", FieldConfig(backend="hashgrid", eval_every=40, **budget))
        t_h, target, steps_h = time_to(hg, None, args.hashgrid_minutes)
        first = next(h for h in hg.history if h["holdout_psnr"] >= target)["train_seconds"]
        vx = Trainer(dataset, Path(tmp) / "voxel", FieldConfig(backend="voxel", eval_every=25, **budget))
        t_v, reached, steps_v = time_to(vx, target, 2 * args.hashgrid_minutes)
    print(f"hash grid (torch, CPU): {target:.2f} dB held-out PSNR after {first:.0f} s of training "
          f"({steps_h} steps in {t_h:.0f} s)")
    print(f"voxel grid (numba): {reached:.2f} dB after {t_v:.0f} s ({steps_v} steps)")
    print(f"ratio, training time to {target:.2f} dB: hash grid / voxel = {first / t_v:.1f}x")
    print(f"reproduce: {COMMAND} --hashgrid-minutes {args.hashgrid_minutes:g}")


if __name__ == "__main__":
    main()
