"""The field's two bakes against the field they were baked from and against the town, same run.

Renders the car camera's 64x64 view at the ground capture's car poses with the fitted field's own renderer
(``render_image`` on the run's EMA weights), the volumetric bake (``volumetric.npz``) and the surface bake
(``surface.npz``), one view per call, and reports each one's frames/s and rays/s, their ratios, the surface
bake's leaps per ray, and PSNR, SSIM and depth error against the reference town's images and depth (and
PSNR against the unbaked field).

Run: python benchmarks/bench_bake.py --run runs/field1 [--scene nerfgym/scenes/default]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from nerfgym.cameras import Camera
from nerfgym.data.transforms import load_transforms
from nerfgym.envs.scene import default_scene
from nerfgym.field.backend import render_image
from nerfgym.field.metrics import psnr, ssim
from nerfgym.field.run import load_field
from nerfgym.render.reference import ReferenceRenderer
from nerfgym.render.surface import SurfaceRenderer
from nerfgym.render.volumetric import VolumetricRenderer
from nerfgym.scene_folder import SurfaceField, VolumetricField, bake_path
from nerfgym.town.layout import Town

COMMAND = "python benchmarks/bench_bake.py"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="the fitted run the scene was baked from")
    parser.add_argument("--scene", default=str(default_scene()), help="scene folder with both bakes")
    parser.add_argument("--views", type=int, default=50)
    args = parser.parse_args()

    fitted = load_field(args.run)
    ground = load_transforms(Path(fitted.dataset).parent / "ground")  # the car views beside the aerial dataset
    poses = ground.c2w[np.linspace(0, len(ground) - 1, args.views).astype(int)]
    cam = Camera.from_fov(64, 64, 90)
    scene = Path(args.scene)
    bakes = {"surface": SurfaceRenderer(SurfaceField.load(bake_path(scene, "surface"))),
             "volumetric": VolumetricRenderer(VolumetricField.load(bake_path(scene, "volumetric")))}
    truth, truth_depth = ReferenceRenderer(Town.load(scene)).render(poses, cam)

    def timed(render) -> tuple[list, list, float]:
        render(poses[0])  # compile
        t0 = time.perf_counter()
        out = [render(p) for p in poses]
        return [o[0] for o in out], [o[1] for o in out], (time.perf_counter() - t0) / len(poses)

    views = {name: timed(lambda p, r=r: tuple(x[0] for x in r.render(p[None], cam))) for name, r in bakes.items()}
    views["unbaked field"] = timed(lambda p: (lambda rgb, depth, _: ((rgb * 255 + 0.5).astype(np.uint8), depth))(
        *render_image(fitted.field, p, cam)))
    _, _, hit, leaps = bakes["surface"].trace(poses, cam)

    def score(rgb, depth):
        p = float(np.mean([psnr(x / 255.0, y / 255.0) for x, y in zip(rgb, truth, strict=True)]))
        s = float(np.mean([ssim(x / 255.0, y / 255.0) for x, y in zip(rgb, truth, strict=True)]))
        d, t = np.stack(depth), truth_depth
        both = np.isfinite(d) & np.isfinite(t)
        return p, s, float(np.abs(d[both] - t[both]).mean()), float((np.isfinite(d) != np.isfinite(t)).mean())

    size = {name: bake_path(scene, name).stat().st_size / 1e6 for name in bakes}
    unbaked = views["unbaked field"][0]
    print(f"{len(poses)} car-camera views, 64x64, one view per call; scene {scene}")
    print("| renderer | file | frames/s | Mrays/s | vs volumetric | PSNR vs town | SSIM vs town "
          "| depth MAE vs town [m] | sky/hit disagree | PSNR vs unbaked |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    t_vol = views["volumetric"][2]
    for name, (rgb, depth, t) in views.items():
        p, s, d, miss = score(rgb, depth)
        mb = f"{size[name]:.1f} MB" if name in size else "-"
        vs = float(np.mean([psnr(x / 255.0, y / 255.0) for x, y in zip(rgb, unbaked, strict=True)]))
        print(f"| {name} | {mb} | {1 / t:.1f} | {64 * 64 / t / 1e6:.2f} | {t_vol / t:.2f}x | {p:.2f} | {s:.3f} | "
              f"{d:.3f} | {miss:.3f} | {vs:.2f} |")
    print(f"surface bake: {leaps.mean():.1f} leaps per ray (median {np.median(leaps):.0f}, max {leaps.max()}), "
          f"{(hit >= 0).mean():.0%} of rays hit a surface or the ground")
    print(f"reproduce: {COMMAND} --run {args.run} --scene {args.scene} --views {args.views}")


if __name__ == "__main__":
    main()
