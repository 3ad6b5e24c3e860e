"""Street views of fitted fields beside the reference town's, at the ground capture's poses with the most house.

Writes one picture: a row per pose; the reference view, then each column's view at the same pose: a fitted run
folder shows its field, a scene folder (``nerfgym bake``'s output) its surface bake, what the env renders.

Run: python examples/street_views.py runs/town1/ground runs/field1_old runs/field1 runs/scene1 \
         --out docs/images/street_views.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from nerfgym.data.transforms import load_transforms
from nerfgym.field.backend import render_views
from nerfgym.field.run import load_field
from nerfgym.field.street import spread
from nerfgym.io import write_png
from nerfgym.render.surface import SurfaceRenderer
from nerfgym.scene_folder import SURFACE_FILE, SurfaceField
from nerfgym.town.config import CLASSES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("ground", help="a ground capture (transforms.json or its folder) with semantic masks")
    parser.add_argument("runs", nargs="+", help="fitted run folders or scene folders, one column each")
    parser.add_argument("--poses", type=int, default=4, help="rows: poses, picked among 50 evenly spaced views")
    parser.add_argument("--scale", type=int, default=2, help="pixel repeat of the picture")
    parser.add_argument("--out", default="runs/street_views.png")
    args = parser.parse_args()

    gds = load_transforms(args.ground)
    if gds.semantics is None:
        parser.error(f"{args.ground}: no semantic masks to find the houses in")
    pick = spread(len(gds), 50)  # the views nerfgym eval scores
    house = np.isin(gds.semantics[pick], CLASSES["house"]).mean((1, 2))
    ranked = pick[np.argsort(-house)]  # every few ranks apart, so that the rows are not one street corner
    pick = ranked[np.linspace(0, len(ranked) // 2, args.poses).round().astype(int)]
    columns = [gds.images[pick].astype(np.float64) / 255]
    for run in args.runs:
        if (Path(run) / SURFACE_FILE).exists():
            rgb = SurfaceRenderer(SurfaceField.load(Path(run) / SURFACE_FILE)).render(gds.c2w[pick], gds.camera(0))[0]
            columns.append(rgb / 255.0)
        else:
            columns.append(render_views(load_field(run).field, gds.c2w[pick], gds.camera(0))[0])
    picture = np.concatenate([np.concatenate(list(c), 0) for c in columns], 1)
    picture = np.repeat(np.repeat(picture, args.scale, 0), args.scale, 1)
    write_png(args.out, (np.clip(picture, 0, 1) * 255 + 0.5).astype(np.uint8))
    print(f"wrote {args.out}: reference | " + " | ".join(args.runs) + f", one row per pose ({pick.tolist()})")


if __name__ == "__main__":
    main()
