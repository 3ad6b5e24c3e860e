"""What the car sees: the baked field's view against the reference town's at the same poses, and the map.

Writes one picture: per pose, the 64x64 observation (field), the same view rendered larger from the
field and from the reference town, and the env's map view.

Run: python examples/field_vs_reference.py --out docs/images/field_vs_reference.png
"""

from __future__ import annotations

import argparse

import cv2
import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.envs.scene import load_scene
from nerfgym.io import write_png


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="runs/field_vs_reference.png")
    parser.add_argument("--route", default="outer")
    parser.add_argument("--starts", type=float, nargs="+", default=[1.0, 6.0, 12.5],
                        help="distances along the route [m]")
    args = parser.parse_args()

    env = gym.make("NerfCity-v0", route=args.route, render_mode="rgb_array")
    scene = load_scene()
    field, reference = scene.renderer("surface"), scene.renderer("reference")
    big = env.unwrapped.config.car_camera.intrinsics(256, 192)
    rows = []
    for start in args.starts:
        obs, _ = env.reset(seed=0, options={"start": start})
        pose = env.unwrapped.camera_poses()
        views = [np.repeat(np.repeat(obs, 3, 0), 3, 1)[:192], field.render(pose, big)[0][0],
                 reference.render(pose, big)[0][0]]
        map_view = cv2.resize(env.render(), (192, 192), interpolation=cv2.INTER_AREA)
        rows.append(np.concatenate([*views, map_view], axis=1))
    write_png(args.out, np.concatenate(rows, axis=0))
    print(f"wrote {args.out}: observation (64x64, field) | field | reference town | map, one row per pose")


if __name__ == "__main__":
    main()
