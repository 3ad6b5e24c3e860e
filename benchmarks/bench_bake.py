"""The baked field against the field it was baked from, same run: speed and fidelity.

Renders the car camera's 64x64 view at the ground capture's car poses with the fitted field's own
renderer (``render_image`` on the run's EMA weights) and with the baked renderer, and reports the
frames per second of each, their ratio, and the baked view's PSNR against the unbaked one (and of
both against the reference town's images).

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
from nerfgym.field.metrics import psnr
from nerfgym.field.run import load_field
from nerfgym.grid import BakedField
from nerfgym.render.baked import BakedRenderer
from nerfgym.render.reference import ReferenceRenderer
from nerfgym.town.layout import Town

COMMAND = "python benchmarks/bench_bake.py"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="the fitted run the scene was baked from")
    parser.add_argument("--scene", default=str(default_scene()), help="scene folder with baked.npz")
    parser.add_argument("--views", type=int, default=50)
    args = parser.parse_args()

    fitted = load_field(args.run)
    ground = load_transforms(Path(fitted.dataset).parent / "ground")  # the car views beside the aerial dataset
    poses = ground.c2w[np.linspace(0, len(ground) - 1, args.views).astype(int)]
    cam = Camera.from_fov(64, 64, 90)
    baked = BakedRenderer(BakedField.load(Path(args.scene) / "baked.npz"))
    reference = ReferenceRenderer(Town.load(args.scene))

    baked.render(poses[:1], cam)  # compile
    t0 = time.perf_counter()
    fast = [baked.render(p[None], cam)[0][0] for p in poses]
    t_baked = (time.perf_counter() - t0) / len(poses)
    t0 = time.perf_counter()
    slow = [(render_image(fitted.field, p, cam)[0] * 255 + 0.5).astype(np.uint8) for p in poses]
    t_field = (time.perf_counter() - t0) / len(poses)
    truth = reference.render(poses, cam)[0]

    def mean_psnr(a, b):
        return float(np.mean([psnr(x / 255.0, y / 255.0) for x, y in zip(a, b, strict=True)]))

    size = (Path(args.scene) / "baked.npz").stat().st_size / 1e6
    print(f"{len(poses)} car-camera views, 64x64, one view per call")
    print(f"baked renderer:        {1 / t_baked:7.1f} frames/s ({size:.1f} MB file)")
    print(f"unbaked field (peer):  {1 / t_field:7.1f} frames/s   ratio {t_field / t_baked:.1f}x")
    print(f"PSNR baked vs unbaked: {mean_psnr(fast, slow):.2f} dB")
    print(f"PSNR vs the reference town: baked {mean_psnr(fast, truth):.2f} dB, unbaked {mean_psnr(slow, truth):.2f} dB")
    print(f"reproduce: {COMMAND} --run {args.run} --scene {args.scene} --views {args.views}")


if __name__ == "__main__":
    main()
