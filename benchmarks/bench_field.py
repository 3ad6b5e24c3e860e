"""Time to the same held-out PSNR: the default voxel backend against the paper's hash grid in plain torch.

Both fit the default town's 100 aerial images (256x192) in this run. The hash grid trains for a
fixed budget; the PSNR it reaches is the target; then the voxel grid trains until it reaches
that PSNR. The ratio of the two training times (held-out evaluations left out) is the figure.

With ``--profile``: where the default fit's time goes instead. ``nerfgym fit``'s defaults run for ``--steps``
steps (default: 300 into the finest grid) with a :class:`~nerfgym.field.profile.StepProfile`, which prints the
milliseconds per step of each part (ray sampling, the fused kernel, the sparse optimiser, the EMA, the grid's
upkeep, the pose step, the rest of the field's step) per grid stage, each part's share of the step, and the
milliseconds of one held-out evaluation.

Run: python benchmarks/bench_field.py [--hashgrid-minutes 5] [--dataset runs/town1/aerial]
     python benchmarks/bench_field.py --profile [--steps 1200] [--dataset runs/town1/aerial]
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


PARTS = ("sampling", "kernel", "optimiser", "EMA", "upkeep", "poses", "other")


def profile(dataset: str, out: Path, steps: int | None) -> None:
    """Print the default fit's time per part of a step, per grid stage (the module's docstring)."""
    from nerfgym.field.profile import StepProfile

    config = FieldConfig()
    steps = steps or config.upsample_steps[-1] + 300
    trainer = Trainer(dataset, out, replace(config, max_steps=steps, max_minutes=1e9, checkpoint_minutes=1e9))
    trainer.profile = prof = StepProfile()
    trainer.run(progress=False, save=False)
    print("| grid | steps | " + " | ".join(f"{p} [ms]" for p in PARTS) + " | step [ms] | kernel share | "
          "optimiser share | one evaluation [ms] |")
    print("|---" * (len(PARTS) + 6) + "|")
    for stage, steps_in in prof.steps.items():
        ms = {p: prof.ms_per_step(stage, p) for p in PARTS}
        inner = sum(ms[p] for p in ("kernel", "optimiser", "EMA", "upkeep"))
        ms["other"] = prof.ms_per_step(stage, "step") - inner
        total = ms["sampling"] + prof.ms_per_step(stage, "step") + ms["poses"]
        evals = prof.calls[stage]["evaluation"]
        one_eval = f"{1e3 * prof.seconds[stage]['evaluation'] / evals:.0f}" if evals else "-"
        print(f"| {stage} | {steps_in} | " + " | ".join(f"{ms[p]:.1f}" for p in PARTS)
              + f" | {total:.1f} | {ms['kernel'] / total:.0%} | {ms['optimiser'] / total:.0%} | {one_eval} |")
    print(f"reproduce: {COMMAND} --profile --steps {steps}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", help="aerial dataset (default: build the default town in a temp folder)")
    parser.add_argument("--hashgrid-minutes", type=float, default=5.0)
    parser.add_argument("--profile", action="store_true", help="time each part of the default fit's step instead")
    parser.add_argument("--steps", type=int, help="--profile's steps (default: 300 into the finest grid)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        dataset = args.dataset
        if dataset is None:
            from nerfgym.capture import CaptureConfig, capture_town
            from nerfgym.town import TownConfig

            capture_town(tmp, TownConfig(), CaptureConfig(), progress=False)
            dataset = str(Path(tmp) / "aerial")
        if args.profile:
            profile(dataset, Path(tmp) / "profile", args.steps)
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
