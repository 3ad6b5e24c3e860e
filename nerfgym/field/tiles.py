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
``render`` and ``bake`` read it as they read one fit. :mod:`nerfgym.field.tiled_fit` fits the tiles, one after
another or as Ray tasks.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.field.backend import CHECKPOINT, TRAINING_ONLY, field_from_checkpoint, read_checkpoint
from nerfgym.field.config import FieldConfig
from nerfgym.grid import grid_shape
from nerfgym.io import read_artifact

TILES_FILE = "tiles.json"
TILES_FORMAT = "nerfgym.field_tiles"
TILES_VERSION = 1
EXECUTORS = ("sequential", "ray")  # how the tiles are fitted: one after another, or as Ray tasks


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

    def rays(self, c2w: np.ndarray, train_idx: np.ndarray, held_idx: np.ndarray,
             dirs_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """What the tile trains and is scored on, of the views c2w (N, 4, 4) whose pixels' camera-frame directions
        are ``dirs_cam`` (P, 3): the training pixels whose ground point falls in its box and the held-out ones in
        its core. Returns the views that have any (sorted indices into c2w), the training and held-out ones among
        them (positions in those), and the two sets of pixels as flat indices into (views kept, pixels)."""
        views: list[list[int]] = [[], []]
        pixels: list[list[np.ndarray]] = [[], []]
        for which, idx in enumerate((train_idx, held_idx)):
            for i in idx:
                xy, down = ground_points(c2w[i], dirs_cam)
                keep = np.flatnonzero(down & self.inside(xy, core=which == 1))
                if len(keep):
                    views[which].append(int(i))
                    pixels[which].append(keep)
        kept = np.array(sorted(views[0] + views[1]), np.int64)
        position = np.full(len(c2w), -1, np.int64)
        position[kept] = np.arange(len(kept))
        flat = tuple(np.concatenate([position[v] * len(dirs_cam) + k for v, k in zip(views[w], pixels[w], strict=True)]
                                    or [np.zeros(0, np.int64)]) for w in (0, 1))
        return kept, position[views[0]], position[views[1]], flat  # type: ignore[return-value]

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


def stitch_into(field, run: str | os.PathLike, spec: dict) -> tuple[int, float]:
    """Copy each finished tile's core (its weights and their moving average) into ``field``, a voxel field of the
    whole box (:class:`~nerfgym.field.units.SceneUnits`), which ends at its finest stage holding them. Returns the
    tiles' steps and training seconds, summed. ArtifactError if a tile has not finished."""
    inner = field.backend
    grid = np.empty((*grid_shape(inner.box, inner.config.resolution), 4), np.float32)
    ema = np.empty_like(grid)
    steps, seconds = 0, 0.0
    for t in spec["tiles"]:
        path = Path(run) / t["run"] / CHECKPOINT
        if not path.exists():
            raise ArtifactError(f"{path.parent}: tile {t['index']} has no checkpoint; rerun nerfgym fit --tiles to "
                                "fit it")
        header, arrays = read_checkpoint(path, skip=TRAINING_ONLY)
        if header["step"] < t["config"]["max_steps"]:
            raise ArtifactError(f"{path.parent}: tile {t['index']} stopped at step {header['step']} of "
                                f"{t['config']['max_steps']}; rerun nerfgym fit --tiles to finish it")
        tile = field_from_checkpoint(header, arrays).backend
        (i0, i1, j0, j1), (f0, _, g0, _) = t["core"], t["fit"]
        core = np.s_[i0 - f0:i1 - f0, j0 - g0:j1 - g0]
        grid[i0:i1, j0:j1], ema[i0:i1, j0:j1] = tile.grid[core], tile.ema[core]
        steps += header["step"]
        seconds += float(header["elapsed"])
    inner.load_grid(grid, ema)
    return steps, seconds

