"""Time to the same held-out PSNR: the default voxel backend against the paper's hash grid in plain torch.

Both fit the default town's 100 aerial images (256x192) in this run. The hash grid trains for a
fixed budget; the PSNR it reaches is the target; then the voxel grid trains until it reaches
that PSNR. The ratio of the two training times (held-out evaluations left out) is the figure.

Run: python benchmarks/bench_field.py [--hashgrid-minutes 5] [--dataset runs/town1/aerial]
"""

from __future__ import annotations

import argparse
import tempfile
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dataset", help="aerial dataset (default: build the default town in a temp folder)")
    parser.add_argument("--hashgrid-minutes", type=float, default=5.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        dataset = args.dataset
        if dataset is None:
            from nerfgym.capture import CaptureConfig, capture_town
            from nerfgym.town import TownConfig

            capture_town(tmp, TownConfig(), CaptureConfig(), progress=False)
            dataset = str(Path(tmp) / "aerial")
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
