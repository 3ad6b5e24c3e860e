"""Where a fitted field keeps its haze: a top view of its mean density in a band of heights.

Bright is dense: houses cut through the band as solid shapes, and haze shows as a glow or as
streaks along the aerial views that alone see it.

Run: python examples/density_map.py runs/field1 --low 0.3 --high 0.5 --out runs/field1/density_0.3-0.5.png
"""

from __future__ import annotations

import argparse

import numpy as np

from nerfgym.field.run import load_field
from nerfgym.grid import density
from nerfgym.io import write_png


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("run", help="a fitted run folder")
    parser.add_argument("--low", type=float, default=0.3, help="bottom of the band [m above z = 0]")
    parser.add_argument("--high", type=float, default=0.5, help="top of the band [m]")
    parser.add_argument("--full-scale", type=float, default=2.0, help="density shown white [1/m]")
    parser.add_argument("--out", default="runs/density_map.png")
    args = parser.parse_args()

    fitted = load_field(args.run)
    grid, _ = fitted.field.raw_grid()
    z = np.linspace(fitted.box[0, 2], fitted.box[1, 2], grid.shape[2])
    band = (z >= args.low) & (z < args.high)
    if not band.any():
        parser.error(f"--low {args.low} --high {args.high}: no grid level in the band (the box spans z "
                     f"{fitted.box[0, 2]:.2f}..{fitted.box[1, 2]:.2f} m)")
    mean = density(grid[:, :, band, 0]).mean(axis=2)  # (nx, ny)
    picture = np.flipud(np.clip(mean / args.full_scale, 0, 1).T)  # north up
    write_png(args.out, np.repeat((picture * 255 + 0.5).astype(np.uint8)[..., None], 3, axis=2))
    print(f"wrote {args.out}: mean density {args.low}-{args.high} m up, white = {args.full_scale} /m or more")


if __name__ == "__main__":
    main()
