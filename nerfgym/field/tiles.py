"""Tiles: a town too large for one fit, cut into overlapping tiles that are fitted alone and stitched into one field.

Block-NeRF fits a city as blocks and blends them at render time; here the blocks are copied into one grid once, so
that the bake and the env see one field as before. :func:`layout` cuts the final voxel grid a single fit would end on
(the scene box at ``FieldConfig.resolution``) along x and y, on its vertex lattice: each tile supplies its core's
vertices and is fitted over its core plus ``overlap`` metres on each side (:class:`TileRegion`, which the
:class:`~nerfgym.field.trainer.Trainer` takes), on the image rays whose ground point (z = 0) falls there, and for the
single fit's steps in proportion to those rays (every training pixel gets the rays it would get in one fit). Near
its outer edge a tile is wrong where rays came in through its side past what a neighbour holds; that lies in the
overlap, which the stitch leaves out, so the overlap should be at least the box's height (rays at 45 degrees).

A tiled run folder holds ``tiles.json`` (format, version, the config and seed, the layout) and a run folder per
tile, ``tile_K/``. :func:`stitch_into` copies each tile's core (weights and average) into one field of the whole box:
:func:`nerfgym.field.run.load_field` and :meth:`Trainer.from_run` do so for a tiled folder, so that ``nerfgym eval``,
``render`` and ``bake`` read it as they read one fit. The tiles are fitted one after another, or as Ray tasks
(:func:`fit_tiles`' ``executor="ray"``; Ray comes with the rllib extra).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.field.config import FieldConfig
from nerfgym.grid import grid_shape
from nerfgym.io import read_artifact, write_artifact

TILES_FILE = "tiles.json"
TILES_FORMAT = "nerfgym.field_tiles"
TILES_VERSION = 1
EXECUTORS = ("sequential", "ray")
RESULTS = ("steps", "seconds", "peak_rss_gb")  # what tiles.json adds to a tile's layout once it is fitted


@dataclass(frozen=True)
class TileRegion:
    """Where a tile is fitted, and the part of it that it supplies."""

    box: np.ndarray
    """(2, 3) [m]: the box it is fitted in, its core plus the overlap, the scene box's full height."""
    core: np.ndarray
    """(2, 2) [m]: the xy min and max corners of its core."""

    def inside(self, xy: np.ndarray, core: bool = False) -> np.ndarray:
        """Whether points (..., 2) [m] lie in the fitted box's xy (or, with ``core``, in the core)."""
        lo, hi = (self.core[0], self.core[1]) if core else (self.box[0, :2], self.box[1, :2])
        return np.all((xy >= lo) & (xy <= hi), axis=-1)

    def to_dict(self) -> dict:
        return {"box": self.box.tolist(), "core": self.core.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> TileRegion:
        return cls(np.asarray(d["box"], np.float64), np.asarray(d["core"], np.float64))


def ground_points(c2w: np.ndarray, dirs_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where a view's pixel rays meet the ground plane z = 0: points (P, 2) [m], and which rays do (looking down)."""
    d = dirs_cam @ c2w[:3, :3].T
    down = d[:, 2] < -1e-9
    t = np.where(down, -c2w[2, 3] / np.where(down, d[:, 2], -1.0), 0.0)
    return c2w[:2, 3] + t[:, None] * d[:, :2], down


def tile_counts(n: int, extent: np.ndarray) -> tuple[int, int]:
    """(tiles along x, along y), n in all, whose tiles are closest to square on a box of xy ``extent`` [m]."""
    pairs = [(a, n // a) for a in range(1, n + 1) if n % a == 0]
    return min(pairs, key=lambda p: abs(math.log((extent[0] / p[0]) / (extent[1] / p[1]))))


def layout(box: np.ndarray, resolution: int, n: int, overlap: float) -> list[dict]:
    """The tiles of the final grid over ``box`` (2, 3) [m] at ``resolution``: per tile its core and fitted vertex
    ranges [start, stop) along x and y of that grid, its :class:`TileRegion` and the resolution its own fit takes
    (its longest side in vertices), so that its finest grid lies on the same lattice."""
    shape = grid_shape(box, resolution)
    cell = (box[1] - box[0]) / (np.array(shape) - 1)
    counts = tile_counts(n, box[1, :2] - box[0, :2])
    ranges = []  # per axis: (core, fitted) vertex ranges of each tile
    for axis in (0, 1):
        cuts = np.round(np.linspace(0, shape[axis] - 1, counts[axis] + 1)).astype(int)
        cuts[-1] = shape[axis]  # the last core keeps the last vertex
        pad = math.ceil(overlap / cell[axis] - 1e-9)
        ranges.append([((int(a), int(b)), (max(0, int(a) - pad), min(shape[axis], int(b) + pad)))
                       for a, b in zip(cuts[:-1], cuts[1:], strict=True)])
        if min(b - a for (a, b), _ in ranges[-1]) < 2:
            raise ConfigError(f"--tiles {n}: {counts[axis]} tiles along {'xy'[axis]} leave fewer than 2 vertices a "
                              f"core on a grid of {shape[axis]}; fewer tiles, or a higher resolution")
    tiles: list[dict] = []
    for (core_y, fit_y) in ranges[1]:
        for (core_x, fit_x) in ranges[0]:
            lo = box[0, :2] + cell[:2] * (fit_x[0], fit_y[0])
            hi = box[0, :2] + cell[:2] * (fit_x[1] - 1, fit_y[1] - 1)
            core = np.array([box[0, :2] + cell[:2] * (core_x[0], core_y[0]),
                             box[0, :2] + cell[:2] * (core_x[1] - 1, core_y[1] - 1)])
            fit_box = np.array([[lo[0], lo[1], box[0, 2]], [hi[0], hi[1], box[1, 2]]])
            want = (fit_x[1] - fit_x[0], fit_y[1] - fit_y[0], shape[2])
            if grid_shape(fit_box, max(want)) != want:
                raise ConfigError(f"--tiles {n}: tile {len(tiles)}'s grid would not lie on the whole grid's vertex "
                                  f"lattice ({grid_shape(fit_box, max(want))} vertices, {want} expected); another "
                                  "--tiles, --tile-overlap or --resolution")
            tiles.append({"index": len(tiles), "run": f"tile_{len(tiles)}", "core": [*core_x, *core_y],
                          "fit": [*fit_x, *fit_y], "region": TileRegion(fit_box, core).to_dict(),
                          "resolution": max(want)})
    return tiles


def tile_config(config: FieldConfig, resolution: int, share: float) -> FieldConfig:
    """A tile's config: ``resolution`` (its own longest side), and the steps of ``config``'s schedule times its
    ``share`` of the training rays."""
    def steps(s: int) -> int:
        return max(1, round(s * share))

    return replace(config, resolution=resolution, max_steps=steps(config.max_steps),
                   upsample_steps=tuple(steps(s) for s in config.upsample_steps),
                   road_prior_warmup=round(config.road_prior_warmup * share))


def read_tiles(run: str | os.PathLike) -> dict:
    """A tiled run folder's ``tiles.json``, checked."""
    path = Path(run) / TILES_FILE
    spec = read_artifact(path, TILES_FORMAT, TILES_VERSION)
    for key in ("dataset", "seed", "scale", "box", "tiles"):
        if key not in spec:
            raise ArtifactError(f"{path}: no {key!r}; expected a file nerfgym fit --tiles wrote")
    return spec


def fit_tile(dataset: str, out: str, config: dict, roads: str | None, seed: int, scale: float, region: dict,
             desc: str, progress: bool) -> dict:
    """Fit (or resume, or leave as it is when finished) one tile's run folder; its steps, training seconds and the
    process's peak RSS [GB] so far. A module-level function of plain arguments, so that a Ray task runs it as the
    sequential loop does."""
    import resource

    from nerfgym.field.trainer import Trainer

    trainer = Trainer(dataset, out, FieldConfig.from_dict(config), roads=roads, seed=seed, scale=scale,
                      tile=TileRegion.from_dict(region))
    trainer.resume()
    if trainer.step < trainer.config.max_steps:
        trainer.run(progress=progress, desc=desc)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux
    return {"steps": trainer.step, "seconds": trainer.elapsed, "peak_rss_gb": peak}


def fit_tiles(dataset: str | os.PathLike, out: str | os.PathLike, config: FieldConfig, n: int,
              overlap: float | None = None, roads: str | os.PathLike | None = None, seed: int = 0,
              executor: str = "sequential", address: str | None = None, progress: bool = True) -> dict:
    """Fit ``dataset`` as ``n`` tiles into the run folder ``out`` (the module docstring); rerun to resume.

    ``overlap`` [m]: fitted beyond each core on every side (None: the scene box's height). ``executor``:
    "sequential" (one tile after another, in this process) or "ray" (a Ray task per tile: a local cluster over this
    machine's cores, or the running cluster at ``address``, whose workers must see ``dataset`` and ``out`` at the
    same paths). Returns the tiles.json written."""
    from nerfgym.data.transforms import load_transforms
    from nerfgym.field.backend import choose_backend, pixel_directions
    from nerfgym.field.scene import scene_box, scene_scale, split
    from nerfgym.scale import at_scale
    from nerfgym.scene_folder import ROADS_FILE

    if executor not in EXECUTORS:
        raise ConfigError(f"fit_tiles: executor must be one of {EXECUTORS}, got {executor!r}")
    if choose_backend(config.backend) != "voxel":
        raise ConfigError(f"--tiles needs the voxel backend (the tiles are stitched on its grid); got backend "
                          f"{config.backend!r}, which resolves to {choose_backend(config.backend)!r}")
    if n < 1 or (overlap is not None and overlap < 0):
        raise ConfigError(f"fit_tiles: n >= 1 tiles and overlap >= 0 [m] expected, got {n} and {overlap}")
    ray = _ray() if executor == "ray" else None  # before any work, so that a missing Ray is said at once
    ds = load_transforms(dataset)
    roads_path = Path(roads).resolve() if roads else ds.path.parent / ROADS_FILE
    scale = scene_scale(ds, roads_path)
    box = scene_box(ds, scale)
    overlap = float(box[1, 2] - box[0, 2]) if overlap is None else float(overlap)
    tiles = layout(box, config.resolution, n, overlap)
    regions = [TileRegion.from_dict(t["region"]) for t in tiles]
    rays, total, dirs = np.zeros(len(tiles)), 0, pixel_directions(ds.camera(0))
    for i in split(len(ds), config.holdout_every)[0]:  # the training rays that meet the ground, and each tile's
        xy, down = ground_points(ds.c2w[i], dirs)
        total += int(np.count_nonzero(down))
        rays += [np.count_nonzero(down & r.inside(xy)) for r in regions]
    for t, k in zip(tiles, rays, strict=True):
        t["share"] = float(k / max(total, 1))
        t["config"] = at_scale(tile_config(config, t["resolution"], t["share"]), scale).to_dict()
    spec = {"dataset": str(ds.path.resolve()), "roads": str(roads_path), "seed": seed, "scale": scale,
            "box": box.tolist(), "overlap": overlap, "tiles": tiles}
    out = Path(out)
    path = out / TILES_FILE
    if path.exists():
        old = read_tiles(out)
        layout_of = [{k: v for k, v in t.items() if k not in RESULTS} for t in old["tiles"]]
        if (old["config"] != _plain(at_scale(config, scale).to_dict()) or old["seed"] != seed
                or layout_of != _plain(tiles)):
            raise ArtifactError(f"{path}: was written for another config, seed or layout; fit into a new --out "
                                "folder, or pass the same options")
    out.mkdir(parents=True, exist_ok=True)
    write_artifact(path, TILES_FORMAT, TILES_VERSION, at_scale(config, scale).to_dict(), spec)
    jobs = [(spec["dataset"], str(out / t["run"]), t["config"], spec["roads"], seed, scale, t["region"],
             f"tile {t['index'] + 1}/{len(tiles)}", progress) for t in tiles]
    done = [fit_tile(*job) for job in jobs] if ray is None else _on_ray(ray, jobs, address)
    for t, d in zip(tiles, done, strict=True):
        t.update(d)
    write_artifact(path, TILES_FORMAT, TILES_VERSION, at_scale(config, scale).to_dict(), spec)  # with the results
    return spec


def _ray():
    """The ray module, or a ConfigError saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise ConfigError("--executor ray needs Ray: pip install 'nerfgym[rllib]' (or ray), or leave --executor "
                          "sequential") from e
    return ray


def _on_ray(ray, jobs: list[tuple], address: str | None) -> list[dict]:
    """Each job's :func:`fit_tile` as a Ray task of one CPU, on the cluster at ``address`` (None: a local one)."""
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, logging_level="warning")
    try:
        task = ray.remote(num_cpus=1)(fit_tile)
        return ray.get([task.remote(*job[:-1], False) for job in jobs])
    finally:
        if started:
            ray.shutdown()


def stitch_into(field, run: str | os.PathLike, spec: dict) -> tuple[int, float]:
    """Copy each finished tile's core (its weights and their moving average) into ``field``, a voxel field of the
    whole box (:class:`~nerfgym.field.units.SceneUnits`), which ends at its finest stage holding them. Returns the
    tiles' steps and training seconds, summed. ArtifactError if a tile has not finished."""
    from nerfgym.field.backend import CHECKPOINT, read_checkpoint
    from nerfgym.field.run import load_field

    inner = field.backend
    grid = np.empty((*grid_shape(inner.box, inner.config.resolution), 4), np.float32)
    ema = np.empty_like(grid)
    steps, seconds = 0, 0.0
    for t in spec["tiles"]:
        folder = Path(run) / t["run"]
        if not (folder / CHECKPOINT).exists():
            raise ArtifactError(f"{folder}: tile {t['index']} has no checkpoint; rerun nerfgym fit --tiles to fit it")
        fitted = load_field(folder)
        if fitted.step < t["config"]["max_steps"]:
            raise ArtifactError(f"{folder}: tile {t['index']} stopped at step {fitted.step} of "
                                f"{t['config']['max_steps']}; rerun nerfgym fit --tiles to finish it")
        (i0, i1, j0, j1), (f0, _, g0, _) = t["core"], t["fit"]
        core = np.s_[i0 - f0:i1 - f0, j0 - g0:j1 - g0]
        grid[i0:i1, j0:j1], ema[i0:i1, j0:j1] = fitted.field.backend.grid[core], fitted.field.backend.ema[core]
        steps += fitted.step
        seconds += float(read_checkpoint(folder / CHECKPOINT, arrays=False)[0]["elapsed"])
    inner.load_grid(grid, ema)
    return steps, seconds


def _plain(value):
    """``value`` as JSON gives it back (tuples as lists): what a tiles.json read compares against."""
    return json.loads(json.dumps(value))
