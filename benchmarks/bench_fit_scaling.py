"""How a fit and its bake grow with the town: ``--grid 3``, ``4`` and ``6`` at the same flight density, cell size
and per-pixel budget.

For each grid, ``nerfgym town --grid G --scenario 1`` flies the same images per square metre as the default town
(the lawnmower's rows and columns grow with the side, the orbit's views with the area), ``nerfgym fit`` keeps the
default cell size (the resolution grows with the side) and the same rays per training pixel (the steps and the
coarse-to-fine schedule grow with the images), and ``nerfgym bake`` bakes it. Each stage runs as its own process,
so that its wall time and peak RSS (``os.wait4``) are its own. Printed per grid: the box's area, the images, the
steps, each stage's wall time and peak RSS, the scene folder's size on disk, the held-out aerial PSNR
(metrics.json) and the surface bake's street PSNR over 50 ground-capture views, then each figure's ratio to
``--grid 3`` beside the area's ratio. Plot: ``docs/images/fit_scaling.png`` (``--plot``).

``--steps`` is the default town's budget (``nerfgym fit``'s default 4000; a smaller one keeps the study short,
and scales every grid alike).

Run: python benchmarks/bench_fit_scaling.py --out runs/scaling [--grids 3 4 6] [--steps 1000] [--plot PNG]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from nerfgym.capture import CaptureConfig
from nerfgym.field.config import FieldConfig
from nerfgym.town import TownConfig, build_town

COMMAND = "python benchmarks/bench_fit_scaling.py"
GROUND_VIEWS = 50


def run_stage(args: list[str], log: Path) -> tuple[float, float]:
    """Run ``nerfgym ARGS`` as a child process; (wall seconds, peak RSS [GB]). Raises if it fails."""
    t0 = time.perf_counter()
    with log.open("w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "nerfgym", *args], stdout=out, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"nerfgym {' '.join(args)} failed ({proc.returncode}); see {log}")
    return time.perf_counter() - t0, usage.ru_maxrss / 2**20  # ru_maxrss is in KiB on Linux


def folder_gb(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 1e9


def street_psnr(scene: Path, ground: Path) -> float:
    """Mean PSNR [dB] of the surface bake in ``scene`` at 50 views spread over the ground capture ``ground``."""
    from nerfgym.data.transforms import load_transforms
    from nerfgym.field.metrics import psnr
    from nerfgym.field.street import spread
    from nerfgym.render.surface import SurfaceRenderer
    from nerfgym.scene_folder import SURFACE_FILE, SurfaceField

    ds = load_transforms(ground)
    pick = spread(len(ds), GROUND_VIEWS)
    rgb, _ = SurfaceRenderer(SurfaceField.load(scene / SURFACE_FILE)).render(ds.c2w[pick], ds.camera(0))
    return float(np.mean([psnr(a / 255.0, b / 255.0) for a, b in zip(rgb, ds.images[pick], strict=True)]))


def plan(grid: int, steps: int) -> dict:
    """``--grid grid``'s town and fit at the default town's flight density, cell size and per-pixel budget (``steps``
    for ``--grid 3``): its box area, lawnmower and orbit, images, fit steps, upsampling steps and resolution."""
    def area(g: int) -> float:
        b = build_town(TownConfig(grid=g)).bounds
        return float((b[2] - b[0]) * (b[3] - b[1]))

    cap, fit, box_area = CaptureConfig(), FieldConfig(), area(grid)
    side = np.sqrt(box_area / area(3))
    lawnmower, orbit = round(cap.lawnmower * side), round(cap.orbit * side**2)
    images = lawnmower**2 + orbit
    scale = images / (cap.lawnmower**2 + cap.orbit)  # rays per training pixel held: steps grow with the images
    fit_steps = round(steps * scale)
    return {"area_m2": box_area, "lawnmower": lawnmower, "orbit": orbit, "images": images, "steps": fit_steps,
            "upsample": [round(s * fit_steps / fit.max_steps) for s in fit.upsample_steps],
            "resolution": round(fit.resolution * side)}


def town_args(grid: int, p: dict, out: Path) -> list[str]:
    """``nerfgym town``'s arguments for the plan ``p`` of ``--grid grid``."""
    return ["town", "--grid", str(grid), "--scenario", "1", "--lawnmower", str(p["lawnmower"]), "--orbit",
            str(p["orbit"]), "--out", str(out)]


def fit_args(p: dict, aerial: Path, out: Path) -> list[str]:
    """``nerfgym fit``'s arguments for the plan ``p`` (no held-out curve: one evaluation at the end)."""
    return ["fit", str(aerial), "--out", str(out), "--quiet", "--max-steps", str(p["steps"]), "--max-minutes", "600",
            "--resolution", str(p["resolution"]), "--upsample-steps", *map(str, p["upsample"]), "--eval-every",
            str(10**9)]


def one_grid(grid: int, out: Path, steps: int) -> dict:
    """Town, fit and bake of ``--grid grid`` at the default town's density, cell size and per-pixel budget."""
    p = plan(grid, steps)
    folder = out / f"grid{grid}"
    folder.mkdir(parents=True, exist_ok=True)
    row: dict = {"grid": grid, **{k: p[k] for k in ("area_m2", "images", "steps", "resolution")}}
    row["town_s"], row["town_gb"] = run_stage(town_args(grid, p, folder / "town"), folder / "town.log")
    row["fit_s"], row["fit_gb"] = run_stage(fit_args(p, folder / "town" / "aerial", folder / "field"),
                                            folder / "fit.log")
    row["bake_s"], row["bake_gb"] = run_stage(["bake", str(folder / "field"), "--out", str(folder / "scene")],
                                              folder / "bake.log")
    metrics = json.loads((folder / "field" / "metrics.json").read_text())["metrics"]
    row["train_s"] = json.loads((folder / "field" / "history.json").read_text())["history"][-1]["train_seconds"]
    row["aerial_psnr"] = metrics["aerial_holdout"]["psnr"]
    row["street_psnr"] = street_psnr(folder / "scene", folder / "town" / "ground")
    row["scene_gb"] = folder_gb(folder / "scene")
    row["checkpoint_gb"] = (folder / "field" / "checkpoint.npz").stat().st_size / 1e9
    return row


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    area = np.array([r["area_m2"] for r in rows]) / rows[0]["area_m2"]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(area, area, "k--", lw=1, label="the area")
    for key, label in (("train_s", "training time"), ("fit_s", "fit wall (with its evaluation)"),
                       ("bake_s", "bake wall"), ("fit_gb", "fit peak RSS"), ("scene_gb", "scene on disk")):
        ax.plot(area, np.array([r[key] for r in rows]) / rows[0][key], "o-", label=label)
    for a, r in zip(area, rows, strict=True):
        ax.annotate(f"--grid {r['grid']}", (a, a), textcoords="offset points", xytext=(4, -12), fontsize=8)
    ax.set_xlabel("box area / --grid 3's")
    ax.set_ylabel("figure / --grid 3's")
    ax.set_title("How a fit and its bake grow with the town")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="folder for the towns, fits and bakes")
    parser.add_argument("--grids", nargs="+", type=int, default=[3, 4, 6])
    parser.add_argument("--steps", type=int, default=FieldConfig().max_steps, help="--grid 3's fit steps")
    parser.add_argument("--plot", type=Path, help="write the figure here (docs/images/fit_scaling.png)")
    args = parser.parse_args()
    if args.grids[0] != 3:
        parser.error("--grids: the first must be 3, the default town every ratio is against")
    rows = []
    for grid in args.grids:
        rows.append(one_grid(grid, args.out, args.steps))
        print(f"--grid {grid} done: {json.dumps(rows[-1])}", flush=True)
    first = rows[0]
    print("| grid | box area [m^2] | images | steps | resolution | fit wall [s] (training) | fit peak RSS [GB] | "
          "bake wall [s] | bake peak RSS [GB] | scene on disk [GB] | aerial PSNR [dB] | street PSNR, surface [dB] |")
    print("|---" * 12 + "|")
    for r in rows:
        print(f"| {r['grid']} | {r['area_m2']:.0f} ({r['area_m2'] / first['area_m2']:.2f}x) | {r['images']} | "
              f"{r['steps']} | {r['resolution']} | {r['fit_s']:.0f} ({r['train_s']:.0f}; "
              f"{r['train_s'] / first['train_s']:.2f}x) | {r['fit_gb']:.2f} ({r['fit_gb'] / first['fit_gb']:.2f}x) | "
              f"{r['bake_s']:.0f} ({r['bake_s'] / first['bake_s']:.2f}x) | {r['bake_gb']:.2f} | "
              f"{r['scene_gb']:.3f} ({r['scene_gb'] / first['scene_gb']:.2f}x) | {r['aerial_psnr']:.2f} | "
              f"{r['street_psnr']:.2f} |")
    (args.out / "scaling.json").write_text(json.dumps(rows, indent=1))
    if args.plot:
        plot(rows, args.plot)
    print(f"reproduce: {COMMAND} --out {args.out} --grids {' '.join(map(str, args.grids))} --steps {args.steps}"
          + (f" --plot {args.plot}" if args.plot else ""))


if __name__ == "__main__":
    main()
