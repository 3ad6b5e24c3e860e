"""A town fitted as tiles against the same town fitted at once: ``--grid 6``, one fit and ``nerfgym fit --tiles 4``.

The town and the fit follow ``bench_fit_scaling.py``'s plan (the default town's flight density, cell size and
per-pixel budget, ``--steps`` for ``--grid 3``). Both are fitted and baked (each stage its own process: wall time
and peak RSS), then compared on:
- held-out aerial PSNR, and the field's street PSNR (``metrics.json``, what ``nerfgym fit`` measures at the end);
- the surface bake's street PSNR over ``--views`` ground views, split into the views that look across a tile border
  (a tenth or more of the ground they see lies in another tile's core than most of it) and the others;
- the seam: held-out aerial PSNR over the pixels whose ground point lies within ``--band`` metres of an inner tile
  border, against the rest;
- memory: the tiled fit's peak RSS while the tiles fit (each tile's, in the one process) against the one fit's.
The figure (``--plot``): a held-out aerial view across a border, reference | one fit | tiles | 4 x |tiles - one
fit|, the tile borders drawn.

Run: python benchmarks/bench_tiles.py --out runs/tiles [--grid 6] [--steps 1000] [--tiles 4] [--tile-overlap M]
     [--plot PNG]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from bench_fit_scaling import fit_args, plan, run_stage, town_args

COMMAND = "python benchmarks/bench_tiles.py"


def stage(args: list[str], log: Path, done: Path, record: Path) -> tuple[float, float]:
    """:func:`run_stage`, unless ``record`` (a JSON of earlier stages) holds this one and ``done`` exists: a rerun
    measures again only what is missing."""
    key = " ".join(args)
    seen = json.loads(record.read_text()) if record.exists() else {}
    if key not in seen or not done.exists():
        seen[key] = run_stage(args, log)
        record.write_text(json.dumps(seen, indent=1))
    return tuple(seen[key])  # type: ignore[return-value]


def tile_of(xy: np.ndarray, cores: np.ndarray) -> np.ndarray:
    """The index of the tile core (T, 2, 2) [m] each point (..., 2) lies in (-1: none)."""
    out = np.full(xy.shape[:-1], -1)
    for k, (lo, hi) in enumerate(cores):
        out[np.all((xy >= lo) & (xy <= hi), axis=-1)] = k
    return out


def border_distance(xy: np.ndarray, cores: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Distance [m] from points (..., 2) to the nearest inner tile border (a core's side inside the scene box)."""
    d = np.full(xy.shape[:-1], np.inf)
    for lo, hi in cores:
        for a in (0, 1):
            for edge in (lo[a], hi[a]):
                if box[0, a] + 1e-6 < edge < box[1, a] - 1e-6:
                    d = np.minimum(d, np.abs(xy[..., a] - edge))
    return d


def street(scene: Path, ground: Path, views: int, cores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per view of ``views`` spread over the ground capture: the surface bake's PSNR, and whether it looks across a
    tile border (a tenth or more of its ground points, from the capture's own depth, in another core than most)."""
    from nerfgym.data.transforms import load_transforms
    from nerfgym.field.backend import pixel_directions
    from nerfgym.field.metrics import psnr
    from nerfgym.field.street import spread
    from nerfgym.render.surface import SurfaceRenderer
    from nerfgym.scene_folder import SURFACE_FILE, SurfaceField

    ds = load_transforms(ground)
    pick = spread(len(ds), views)
    rgb, _ = SurfaceRenderer(SurfaceField.load(scene / SURFACE_FILE)).render(ds.c2w[pick], ds.camera(0))
    dirs = pixel_directions(ds.camera(0))
    scores, across = [], []
    for k, i in enumerate(pick):
        scores.append(psnr(rgb[k] / 255.0, ds.images[i] / 255.0))
        depth = ds.depth[i].reshape(-1) if ds.depth is not None else np.full(len(dirs), np.nan)
        ok = np.isfinite(depth)
        pts = ds.c2w[i, :3, 3] + (depth[ok] / -dirs[ok, 2])[:, None] * (dirs[ok] @ ds.c2w[i, :3, :3].T)
        tiles = tile_of(pts[:, :2], cores)
        counts = np.bincount(tiles[tiles >= 0], minlength=len(cores))
        across.append(counts.sum() > 0 and counts.max() < 0.9 * counts.sum())
    return np.array(scores), np.array(across)


def aerial_band(runs: dict[str, Path], cores: np.ndarray, box: np.ndarray, band: float) -> tuple[dict, tuple]:
    """Held-out aerial PSNR of each run's field near the inner borders (within ``band`` m) and away from them; and
    the view whose ground most crosses a border, rendered by each (reference, renders, border mask)."""
    from nerfgym.field.backend import render_image
    from nerfgym.field.run import load_field
    from nerfgym.field.tiles import ground_points
    from nerfgym.field.trainer import Trainer

    data = Trainer.from_run(runs["one fit"]).data
    fields = {name: load_field(run).field for name, run in runs.items()}
    near_share = []
    errors: dict[str, list] = {name: [[], []] for name in runs}  # squared errors near, away
    for i in data.held_idx:
        xy, down = ground_points(data.ds.c2w[i], data.dirs_cam)
        near = (down & (border_distance(xy, cores, box) < band)).reshape(data.camera.height, data.camera.width)
        near_share.append(near.mean())
        for name, field in fields.items():
            err = ((render_image(field, data.ds.c2w[i], data.camera)[0] - data.images[i]) ** 2).mean(-1)
            errors[name][0].append(err[near])
            errors[name][1].append(err[~near])
    out = {name: {part: -10 * np.log10(np.concatenate(e[k]).mean()) for k, part in enumerate(("near", "away"))}
           for name, e in errors.items()}
    best = int(data.held_idx[int(np.argmax(near_share))])
    xy, down = ground_points(data.ds.c2w[best], data.dirs_cam)
    mask = (down & (border_distance(xy, cores, box) < 0.03)).reshape(data.camera.height, data.camera.width)
    picture = (data.images[best],
               {name: render_image(f, data.ds.c2w[best], data.camera)[0] for name, f in fields.items()}, mask)
    return out, picture


def plot(picture: tuple, path: Path) -> None:
    from nerfgym.io import write_png

    ref, renders, mask = picture
    one, tiled = renders["one fit"], renders["tiles"]
    marked = tiled.copy()
    marked[mask] = (1.0, 0.0, 0.0)  # the tile borders, in red
    row = np.concatenate([ref, one, marked, np.clip(4 * np.abs(tiled - one), 0, 1)], axis=1)
    write_png(path, (row * 255 + 0.5).astype(np.uint8))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="folder for the town, both fits and bakes")
    parser.add_argument("--grid", type=int, default=6)
    parser.add_argument("--steps", type=int, default=1000, help="--grid 3's fit steps (bench_fit_scaling's plan)")
    parser.add_argument("--tiles", type=int, default=4)
    parser.add_argument("--tile-overlap", type=float, help="[m] nerfgym fit --tile-overlap (default: the fit's own, "
                        "the box's height); another overlap fits into its own folder beside the same one fit")
    parser.add_argument("--views", type=int, default=100, help="ground views the surface bakes are scored on")
    parser.add_argument("--band", type=float, default=0.5, help="[m] from an inner border that counts as near it")
    parser.add_argument("--plot", type=Path, help="write the picture here (docs/images/tiles.png)")
    args = parser.parse_args()
    p = plan(args.grid, args.steps)
    town = args.out / "town"
    if not (town / "aerial" / "transforms.json").exists():
        run_stage(town_args(args.grid, p, town), args.out / "town.log")
    overlap = [] if args.tile_overlap is None else ["--tile-overlap", f"{args.tile_overlap:g}"]
    runs = {"one fit": args.out / "one", "tiles": args.out / ("tiled" + (f"_{args.tile_overlap:g}" if overlap else ""))}
    rows: dict[str, dict] = {}
    record = args.out / "stages.json"
    for name, run in runs.items():
        extra = ["--tiles", str(args.tiles), *overlap] if name == "tiles" else []
        row = rows[name] = {}
        row["fit_s"], row["fit_gb"] = stage(fit_args(p, town / "aerial", run) + extra, run.with_suffix(".fit.log"),
                                            run / "metrics.json", record)
        scene = run.with_name(run.name + "_scene")
        row["bake_s"], row["bake_gb"] = stage(["bake", str(run), "--out", str(scene)], run.with_suffix(".bake.log"),
                                              scene / "surface.npz", record)
        metrics = json.loads((run / "metrics.json").read_text())["metrics"]
        row["train_s"], row["aerial"] = metrics["seconds"], metrics["aerial_holdout"]["psnr"]
        row["street_field"] = metrics["street"]["psnr"]
        row["classes"] = {c: v["psnr"] for c, v in metrics["street"].get("classes", {}).items()}
        row["scene"] = scene
    spec = json.loads((runs["tiles"] / "tiles.json").read_text())
    cores = np.array([t["region"]["core"] for t in spec["tiles"]])
    box = np.array(spec["box"])[:, :2]
    tile_gb = max(t["peak_rss_gb"] for t in spec["tiles"]) if "peak_rss_gb" in spec["tiles"][0] else float("nan")
    for row in rows.values():
        row["street_bake"], across = street(row["scene"], town / "ground", args.views, cores)
        row["across"], row["within"] = row["street_bake"][across].mean(), row["street_bake"][~across].mean()
        row["n_across"] = int(across.sum())
    band, picture = aerial_band(runs, cores, box, args.band)
    print(f"--grid {args.grid}: {p['steps']} steps at resolution {p['resolution']}; {args.tiles} tiles, overlap "
          f"{spec['overlap']:.2f} m, steps " + ", ".join(str(t["config"]["max_steps"]) for t in spec["tiles"]))
    print("| fit | fit wall [s] (training) | fit peak RSS [GB] | bake wall [s] | aerial PSNR [dB] | near a border / "
          "away [dB] | street PSNR, field [dB] | street, surface bake [dB] | across a border "
          f"({rows['tiles']['n_across']} of {args.views}) / within one tile [dB] |")
    print("|---" * 9 + "|")
    for name, r in rows.items():
        gb = f"{r['fit_gb']:.2f}" + (f" (tiles fitting: {tile_gb:.2f})" if name == "tiles" else "")
        print(f"| {name} | {r['fit_s']:.0f} ({r['train_s']:.0f}) | {gb} | {r['bake_s']:.0f} | {r['aerial']:.2f} | "
              f"{band[name]['near']:.2f} / {band[name]['away']:.2f} | {r['street_field']:.2f} | "
              f"{r['street_bake'].mean():.2f} | {r['across']:.2f} / {r['within']:.2f} |")
    one, tiled = rows["one fit"], rows["tiles"]
    print("street PSNR per class, field (one fit / tiles): " + ", ".join(
        f"{c} {one['classes'][c]:.2f} / {tiled['classes'].get(c, float('nan')):.2f}" for c in one["classes"]))
    print(f"tiles against one fit: aerial {tiled['aerial'] - one['aerial']:+.2f} dB, street (field) "
          f"{tiled['street_field'] - one['street_field']:+.2f}, street (bake) "
          f"{tiled['street_bake'].mean() - one['street_bake'].mean():+.2f}; views across a border against within "
          f"one tile {tiled['across'] - tiled['within']:+.2f} dB (one fit: {one['across'] - one['within']:+.2f})")
    if args.plot:
        plot(picture, args.plot)
    print(f"reproduce: {COMMAND} --out {args.out} --grid {args.grid} --steps {args.steps} --tiles {args.tiles} "
          + " ".join(overlap) + (f" --plot {args.plot}" if args.plot else ""))


if __name__ == "__main__":
    main()
