"""The surface bake's options, one at a time, against the volumetric bake of the same field, per semantic class.

Bakes ``--run``'s field with ``bake_surface`` under each option set below (the defaults first) and renders
50 views of the ground capture beside the aerial dataset (its own 128x96 camera) with each, and with the
volumetric bake made from the same run. Prints the PSNR against the reference images overall and per class
of :data:`nerfgym.town.config.CLASSES`, the road's depth error and each bake's time.

Run: python benchmarks/bench_surface_options.py --run runs/field1
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from nerfgym.data.transforms import load_transforms
from nerfgym.field.bake import SurfaceBakeConfig, bake, bake_surface
from nerfgym.field.metrics import psnr
from nerfgym.field.run import load_field
from nerfgym.field.street import class_metrics, spread
from nerfgym.field.trainer import split
from nerfgym.render.baked import BakedRenderer
from nerfgym.render.surface import SurfaceRenderer
from nerfgym.town.config import CLASSES
from nerfgym.town.roads import load_road_network

COMMAND = "python benchmarks/bench_surface_options.py"
OPTIONS = {
    "defaults": {},
    "threshold 5 /m": {"threshold": 5.0},
    "roof opacity 0.5": {"roof_opacity": 0.5},
    "roof top = topmost solid cell (roof_opacity 0)": {"roof_opacity": 0.0},
    "no roof fill (fill_height 0)": {"fill_height": 0.0},
    "one colour per cell, not per entry axis (per_face False)": {"per_face": False},
    "street renders only (aerial_weight 0)": {"aerial_weight": 0.0},
    "aerial images only (street_views 0)": {"street_views": 0},
    "neither: the field's colour at the cell": {"street_views": 0, "aerial_weight": 0.0},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="a fitted run whose aerial dataset sits beside its ground capture")
    parser.add_argument("--views", type=int, default=50)
    args = parser.parse_args()

    fitted = load_field(args.run)
    raw, step = fitted.field.raw_grid()
    aerial = load_transforms(fitted.dataset)
    train, _ = split(len(aerial), fitted.config.holdout_every)
    aerial = replace(aerial, images=aerial.images[train], c2w=aerial.c2w[train], K=aerial.K[train])
    ground = load_transforms(Path(fitted.dataset).parent / "ground")
    road = load_road_network(Path(fitted.dataset).parent / "road_network.json")
    pick = spread(len(ground), args.views)
    poses, truth, labels = ground.c2w[pick], ground.images[pick], ground.semantics[pick]
    truth_depth = ground.depth[pick]
    cam = ground.camera(0)
    margin = 1 if fitted.config.haze_threshold > 0 else 4  # as bake_run does
    volumetric = BakedRenderer(bake(raw, fitted.box, step, fitted.field.background, {},
                                    fitted.config.occupancy_threshold, margin=margin))

    def row(name: str, rgb: np.ndarray, depth: np.ndarray, seconds: float | None) -> None:
        m = class_metrics(rgb / 255.0, depth, np.isfinite(depth).astype(float), truth / 255.0, truth_depth, labels)
        overall = np.mean([psnr(a / 255.0, b / 255.0) for a, b in zip(rgb, truth, strict=True)])
        took = "-" if seconds is None else f"{seconds:.0f}"
        print(f"| {name} | {overall:.2f} | " + " | ".join(f"{m[c]['psnr']:.1f}" if c in m else "-" for c in CLASSES) +
              f" | {m['road']['depth_mae']:.3f} | {took} |", flush=True)

    heads = list(CLASSES)
    print(f"{len(pick)} ground-capture views ({cam.width}x{cam.height}) of {ground.path}; PSNR [dB] against them")
    print("| bake | all | " + " | ".join(heads) + " | road depth MAE [m] | bake [s] |")
    print("|---|---|" + "---|" * len(heads) + "---|---|")
    row("volumetric (baked.npz)", *volumetric.render(poses, cam), None)
    for name, opts in OPTIONS.items():
        t0 = time.perf_counter()
        surface = bake_surface(raw, fitted.box, fitted.field.background, {}, volumetric, road, aerial,
                               SurfaceBakeConfig(**opts))
        seconds = time.perf_counter() - t0
        row(f"surface, {name}", *SurfaceRenderer(surface).render(poses, cam), seconds)
    print(f"reproduce: {COMMAND} --run {args.run} --views {args.views}")


if __name__ == "__main__":
    main()
