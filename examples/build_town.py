"""Build a reference town, look at it from a drone and from a car, and read the dataset back.

Run: python examples/build_town.py --out runs/example_town
"""

from __future__ import annotations

import argparse

import numpy as np

from nerfgym.cameras import Camera, look_at, pose_from_xyyaw
from nerfgym.capture import CaptureConfig, capture_town
from nerfgym.data import load_transforms
from nerfgym.io import write_png
from nerfgym.preview import contact_sheet
from nerfgym.render.reference import ReferenceRenderer
from nerfgym.town import TownConfig, build_town


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="runs/example_town")
    parser.add_argument("--scenario", type=int, default=1)
    args = parser.parse_args()

    # 1. the town stage, as `nerfgym town` runs it (smaller captures to be quick)
    capture = CaptureConfig(lawnmower=4, orbit=8, ground_images=16)
    times = capture_town(args.out, TownConfig(scenario=args.scenario), capture)
    print("stage times [s]:", {k: round(v, 1) for k, v in times.items()})

    # 2. render any pose yourself: a drone view and the car's view of the same corner
    town = build_town(TownConfig(scenario=args.scenario))
    renderer = ReferenceRenderer(town)
    lane = town.road.get_lane(("0,0>1,0:o", "0,0>1,0:i", 0))
    x, y = lane.position(0.3, 0.0)
    car = pose_from_xyyaw(x, y, lane.heading_at(0.3), height=0.2, pitch=np.radians(-5))
    drone = look_at(np.array([x - 1.0, y - 1.5, 2.5]), np.array([x + 1.0, y + 0.5, 0.0]))
    cam = Camera.from_fov(256, 192, 80.0)
    rgb, depth = renderer.render(np.stack([drone, car]), cam)
    write_png(f"{args.out}/example_views.png", contact_sheet(list(rgb), columns=2, width=256))
    print(f"car view: nearest surface {np.nanmin(depth[1]):.2f} m, sky in {np.isinf(depth[1]).mean():.0%} of pixels")

    # 3. read the aerial dataset back as a trainer would
    ds = load_transforms(f"{args.out}/aerial")
    print(f"aerial dataset: {len(ds)} images {ds.images.shape[1:]}, fx = {ds.K[0, 0, 0]:.1f} px, "
          f"first camera at {np.round(ds.c2w[0, :3, 3], 2)} m")
    print(f"wrote {args.out}/preview/map.png, {args.out}/example_views.png")


if __name__ == "__main__":
    main()
