"""The field's two bakes beside the town: reference | volumetric bake | surface bake, at three poses on a route.

Writes one picture, a row per pose: the reference town's view, the volumetric bake's (``renderer="volumetric"``)
and the surface bake's (``renderer="surface"``, the env's default), each at 256x192 (left) and as the 64x64
observation the car gets (right, enlarged).

Run: python examples/bake_views.py --out docs/images/bakes.png
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.envs.config import BAKES
from nerfgym.envs.scene import load_scene
from nerfgym.io import write_png

COLUMNS = ("reference", *reversed(BAKES))  # reference | volumetric bake | surface bake


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="runs/bakes.png")
    parser.add_argument("--scene", default=None, help="scene folder (default: the default town)")
    parser.add_argument("--route", default="outer")
    parser.add_argument("--starts", type=float, nargs="+", default=[1.0, 6.0, 12.5],
                        help="distances along the route [m]")
    args = parser.parse_args()

    env = gym.make("NerfCity-v0", scene=args.scene, route=args.route)
    scene = load_scene(args.scene)
    cameras = [env.unwrapped.config.car_camera.intrinsics(w, h) for w, h in ((256, 192), (64, 64))]
    rows = []
    for start in args.starts:
        env.reset(seed=0, options={"start": start})
        pose = env.unwrapped.camera_poses()
        big = [scene.renderer(r).render(pose, cameras[0])[0][0] for r in COLUMNS]
        small = [np.repeat(np.repeat(scene.renderer(r).render(pose, cameras[1])[0][0], 3, 0), 3, 1)[:192]
                 for r in COLUMNS]
        rows.append(np.concatenate(big + small, axis=1))
    write_png(args.out, np.concatenate(rows, axis=0))
    print(f"wrote {args.out}: reference | volumetric bake | surface bake at 256x192, then the same at 64x64, "
          "one row per pose")


if __name__ == "__main__":
    main()
