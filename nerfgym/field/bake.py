"""Bake a fitted run into a scene folder the env loads: ``surface.npz`` and ``baked.npz`` plus the town's road
graph (and layout).

:func:`bake_surface` turns the field into opaque cells over the ground plane z = 0, coloured by least squares
to views of the field and to the aerial images (:class:`nerfgym.grid.SurfaceField`, rendered by
:mod:`nerfgym.render.surface`, one hit per ray: the env's ``renderer="field"``). :func:`bake` freezes the
field's raw grid as it is (:class:`nerfgym.grid.BakedField`, one byte per value), with each cell's distance to
the nearest seen and the nearest dense cell so that :mod:`nerfgym.render.baked` leaps through empty space and
takes long samples through thin fog (``renderer="volumetric"``). Both remove floaters: whatever dense is not
connected to the ground goes.
"""

from __future__ import annotations

import itertools
import os
import warnings
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from nerfgym.cameras import Camera
from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.field.run import CHECKPOINT, load_field
from nerfgym.grid import COLOUR_RANGE, SOLID, BakedField, SurfaceField, density, surface_cells
from nerfgym.io import atomic_write_bytes
from nerfgym.render.baked import BakedRenderer

if TYPE_CHECKING:
    from highway_env.road.road import RoadNetwork

    from nerfgym.data.transforms import Dataset

BAKED_FILE = "baked.npz"
SURFACE_FILE = "surface.npz"


@dataclass(frozen=True)
class SurfaceBakeConfig:
    """How :func:`bake_surface` turns a fitted field into opaque surfaces. Lengths in metres."""

    threshold: float = 10.0
    """Density [1/m] of a cell (its 8 vertices' mean raw value, activated) from which it is solid."""
    fill_height: float = 0.15
    """A column whose top (see roof_opacity) lies this high above the ground, in a raised area of roof_min_area
    or more, is a roof: the cells under it are filled down to the ground, so walls are opaque (0: no fill).
    The default suits the built-in tenth-scale towns."""
    roof_opacity: float = 0.3
    """A column's top is the cell where a vertical ray from above reaches this opacity (what aerial views see
    best); 0: its topmost solid cell."""
    roof_min_area: float = 0.05
    """Smallest raised area [m^2] that is filled: a floater or a tree's crown is smaller than a roof."""
    ground_tolerance: float = 0.03
    """The fitted ground is replaced by the plane z = 0 (the world frame's ground): solid cells lower than this
    go, but for those under a roof. The default suits the built-in tenth-scale towns."""
    street_views: int = 600
    """Renders of the field (its volumetric bake) at street-level poses that the colours are fitted to."""
    street_size: int = 96
    """Their width and height [px]."""
    per_face: bool = True
    """A colour per surface cell and entry axis (a roof's edge shows the roof from above and the wall from the
    side); False: one per cell."""
    carve: int = 2
    """Passes of carving by the aerial views: a surface cell that an aerial training ray hits in front of where
    the field (its volumetric bake) says that ray ends, by carve_margin or more, more often than at it, goes
    (0: none)."""
    carve_margin: float = 0.05
    """[m] along the camera's axis (see carve)."""
    aerial_weight: float = 5.0
    """Weight of an aerial training image's pixel in the colour fit, against a street render's (0: street
    renders alone)."""
    seed: int = 0
    """Seed of the street-level poses."""

    def __post_init__(self) -> None:
        if self.threshold <= 0 or self.fill_height < 0 or self.roof_min_area < 0 or self.street_views < 0:
            raise ConfigError(f"SurfaceBakeConfig: threshold > 0, fill_height, roof_min_area and street_views >= 0 "
                              f"expected, got {self}")
        if self.carve < 0 or self.carve_margin <= 0:
            raise ConfigError(f"SurfaceBakeConfig: carve >= 0 and carve_margin > 0 expected, got carve={self.carve}, "
                              f"carve_margin={self.carve_margin}")


def bake_run(run: str | os.PathLike, out: str | os.PathLike,
             surface: SurfaceBakeConfig | None = SurfaceBakeConfig()) -> tuple[BakedField, SurfaceField | None]:
    """Freeze ``run``'s field (its EMA weights) into ``out/baked.npz`` (volumetric) and ``out/surface.npz``
    (opaque surfaces, unless ``surface`` is None); write the road network and, when the dataset came from a
    reference town, its ``scene.json`` beside it. Needs the run folder alone; the surfaces' colours are fitted
    to its aerial training images too when its dataset is still where it was fitted."""
    from nerfgym.data.transforms import load_transforms
    from nerfgym.field.trainer import split
    from nerfgym.town.roads import load_road_network

    fitted = load_field(run)
    if fitted.road_network_json is None:
        raise ArtifactError(f"{Path(run) / CHECKPOINT}: the run has no road network (there was none beside its "
                            "dataset, nor given by --roads, when it was fitted); a scene needs one")
    raw, step = fitted.field.raw_grid()
    config = {"field": fitted.config.to_dict(), "run": str(Path(run).resolve()), "steps": fitted.step,
              "town": fitted.town}
    # a field whose air was cleared holds little to see past one cell: 34 dB against it with 1, 39 with 4, 1.4x faster
    margin = 1 if fitted.config.haze_threshold > 0 else 4
    baked = bake(raw, fitted.box, step, fitted.field.background, config, fitted.config.occupancy_threshold,
                 margin=margin)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    baked.save(out / BAKED_FILE)
    atomic_write_bytes(out / "road_network.json", fitted.road_network_json.encode())
    if fitted.scene_json is not None:
        atomic_write_bytes(out / "scene.json", fitted.scene_json.encode())
    if surface is None:
        return baked, None
    aerial = None
    if Path(fitted.dataset).exists():
        ds = load_transforms(fitted.dataset)
        train, _ = split(len(ds), fitted.config.holdout_every)
        aerial = replace(ds, images=ds.images[train], c2w=ds.c2w[train], K=ds.K[train])
    else:
        warnings.warn(f"{fitted.dataset}: the run's aerial dataset is gone; the surfaces' colours are fitted to the "
                      "field's street-level renders alone", stacklevel=2)
    surf = bake_surface(raw, fitted.box, fitted.field.background, config, BakedRenderer(baked),
                        load_road_network(out / "road_network.json"), aerial, surface)
    surf.save(out / SURFACE_FILE)
    return baked, surf


def bake(raw: np.ndarray, box: np.ndarray, step: float, background, config: dict, fog_threshold: float = 0.5,
         dense_threshold: float = SOLID, max_span: int = 16, margin: int = 4) -> BakedField:
    """Quantise a raw grid (nx, ny, nz, 4) float32 and build its skipping data; floaters go.

    Cells within ``margin`` cells of a vertex denser than ``fog_threshold`` [1/m] are *seen* (as the
    field's own occupancy blocks see them; a field whose air was cleared during the fit holds too little
    beyond one cell to see); the rest is empty space, which rays leap. A cell
    is *dense* when one of its 8 vertices exceeds ``dense_threshold``; between dense cells, rays cross
    thin fog in samples of up to ``max_span`` steps. Dense cells not connected (26-neighbours) to the
    ground layer are floaters and go.
    """
    from scipy import ndimage

    raw = np.asarray(raw, np.float32)
    nx, ny, nz, _ = raw.shape
    sigma = density(raw[..., 0])
    floaters, keep = _ground_connected(sigma, dense_threshold)
    seen = ndimage.binary_dilation(_cells_touching((sigma > fog_threshold) & ~floaters), iterations=margin) | keep
    seen_vertex = _vertices_of(seen)
    lo = float(np.percentile(raw[..., 0], 1))
    hi = max(float(raw[..., 0].max()), lo + 1e-3)
    dens = np.clip(raw[..., 0], lo, hi)
    dens[~seen_vertex] = lo
    grid = np.empty((nx, ny, nz, 4), np.uint8)
    grid[..., 0] = np.rint((dens - lo) / (hi - lo) * 255)
    col = np.clip(raw[..., 1:], -COLOUR_RANGE, COLOUR_RANGE)
    grid[..., 1:] = np.rint((col + COLOUR_RANGE) / (2 * COLOUR_RANGE) * 255)
    grid[~seen_vertex, 1:] = 128  # colour where nothing is seen does not matter: constant, so it compresses
    cell = (np.asarray(box[1], float) - np.asarray(box[0], float)) / (np.array([nx, ny, nz]) - 1)

    def distance_to(mask: np.ndarray) -> np.ndarray:
        if not mask.any():
            return np.full(mask.shape, 255, np.uint8)
        return np.minimum(ndimage.distance_transform_edt(~mask, sampling=cell) / cell.min(), 255).astype(np.uint8)

    opts = {"fog_threshold": fog_threshold, "dense_threshold": dense_threshold, "max_span": max_span, "margin": margin,
            "floater_vertices_removed": int(floaters.sum()), "dense_cells": int(keep.sum()),
            "seen_cells": int(seen.sum())}
    return BakedField(grid, distance_to(seen), distance_to(keep), np.asarray(box, np.float64), (lo, hi),
                      float(step), tuple(np.asarray(c, np.float64) for c in background),  # type: ignore[arg-type]
                      {**config, "bake": opts})


def _cells_touching(vertex_mask: np.ndarray) -> np.ndarray:
    """(nx-1, ny-1, nz-1): cells with at least one of their 8 vertices in the mask."""
    v = vertex_mask
    out = np.zeros(tuple(n - 1 for n in v.shape), bool)
    for a, b, c in np.ndindex(2, 2, 2):
        out |= v[a:a + out.shape[0], b:b + out.shape[1], c:c + out.shape[2]]
    return out


def _vertices_of(cell_mask: np.ndarray) -> np.ndarray:
    """(nx, ny, nz): vertices of at least one cell of the mask."""
    out = np.zeros(tuple(n + 1 for n in cell_mask.shape), bool)
    for a, b, c in np.ndindex(2, 2, 2):
        out[a:a + cell_mask.shape[0], b:b + cell_mask.shape[1], c:c + cell_mask.shape[2]] |= cell_mask
    return out


def _ground_connected(sigma: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Floaters of a density grid (nx, ny, nz) [1/m]: vertices (bool, same shape) of dense cells (a vertex
    over ``threshold``) not connected (26-neighbours) to the ground layer, and the connected cells."""
    from scipy import ndimage

    dense = _cells_touching(sigma > threshold)
    labels, _ = ndimage.label(dense, structure=np.ones((3, 3, 3)))
    grounded = np.unique(labels[:, :, 0])
    keep = np.isin(labels, grounded[grounded > 0])
    return _vertices_of(dense & ~keep) & ~_vertices_of(keep), keep


def bake_surface(raw: np.ndarray, box: np.ndarray, background, config: dict, volumetric: BakedRenderer | None,
                 road: RoadNetwork | None, aerial: Dataset | None = None,
                 options: SurfaceBakeConfig = SurfaceBakeConfig()) -> SurfaceField:
    """Opaque surfaces of a raw grid (nx, ny, nz, 4) float32 over the ground plane z = 0: solid cells, roofs
    filled down to the ground, floaters dropped, nothing on ``road``'s drivable surface, what ``aerial``'s views
    see through carved (by ``volumetric``'s depth), and the colours of each
    surface cell's faces and of the ground fitted by least squares to ``volumetric``'s renders at street-level
    poses on ``road`` and to ``aerial``'s images (the field's colour where neither sees it)."""
    from scipy import ndimage

    box = np.asarray(box, np.float64)
    cell_raw = _cell_mean(np.asarray(raw, np.float32))  # (nx-1, ny-1, nz-1, 4)
    sigma = density(cell_raw[..., 0])  # [1/m] per cell
    solid = sigma > options.threshold
    cell = (box[1] - box[0]) / np.array(solid.shape)
    bottoms = box[0, 2] + np.arange(solid.shape[2]) * cell[2]  # each cell layer's lower face [m]
    ground = int(np.searchsorted(bottoms, 0.0, side="right") - 1)  # the layer holding z = 0
    if options.roof_opacity > 0:  # each column's top: the layer where a ray from above reaches that opacity
        tau = np.cumsum((sigma * cell[2])[:, :, ::-1], axis=2)[:, :, ::-1]
        tops = (tau >= -np.log1p(-options.roof_opacity)).sum(2) - 1
    else:  # its topmost solid cell (-1: none)
        tops = np.where(solid.any(2), solid.shape[2] - 1 - np.argmax(solid[:, :, ::-1], axis=2), -1)
    roofs = np.zeros(solid.shape[:2], bool)
    if options.fill_height > 0:
        raised = bottoms[np.maximum(tops, 0)] >= options.fill_height
        areas, n = ndimage.label(raised, np.ones((3, 3), bool))
        size = np.bincount(areas.ravel(), minlength=n + 1) * cell[0] * cell[1]
        roofs = (size >= options.roof_min_area)[areas] & raised
    if road is not None:  # the drivable surface is free space: nothing solid stands on it
        free = _columns_on(road, box, solid.shape[:2])
        roofs &= ~free
        solid[free] = False
    fill = roofs[..., None] & (np.arange(solid.shape[2]) >= ground) & (np.arange(solid.shape[2]) <= tops[..., None])
    filled = int((fill & ~solid).sum())
    solid |= fill
    # what is not connected to the ground (a roof is, through its fill) is a floater; then the fitted ground
    # itself goes, for the plane z = 0 stands for it
    labels, _ = ndimage.label(solid, structure=np.ones((3, 3, 3)))
    grounded = np.unique(labels[:, :, :ground + 1])
    kept = np.isin(labels, grounded[grounded > 0])
    floaters = int(solid.sum() - kept.sum())
    solid = kept
    solid[:, :, bottoms < options.ground_tolerance] &= roofs[..., None]
    solid[:, :, :ground] = False
    carved = 0
    if aerial is not None and volumetric is not None and options.carve > 0:
        solid, carved = _carve(solid, box, background, aerial, volumetric, options)
    surface = surface_cells(solid)
    colours = np.repeat(_colour_codes(cell_raw[surface][:, 1:])[:, None, :], 3, axis=1)  # the field's colour there
    terrain = np.clip(tops, 0, ground + 1)  # the ground's colour: the field's at its fitted top (or at z = 0)
    ground_colours = _colour_codes(np.take_along_axis(cell_raw[..., 1:], terrain[..., None, None], axis=2)[:, :, 0])
    opts = {**asdict(options), "cells_carved": carved,
            "floaters_removed": floaters, "cells_filled": filled, "solid_cells": int(solid.sum()),
            "surface_cells": int(surface.sum())}
    baked = SurfaceField(solid, colours, ground_colours, box, tuple(np.asarray(c, np.float64) for c in background),  # type: ignore[arg-type]
                         {**config, "surface": opts})
    views = []
    if volumetric is not None and road is not None and options.street_views > 0:
        views.append(street_views(volumetric, street_poses(road, options), options.street_size))
    if aerial is not None and options.aerial_weight > 0:
        views.append([(aerial.c2w, aerial.camera(0), aerial.images, options.aerial_weight)])
    if views:
        fit_colours(baked, itertools.chain(*views), options.per_face)
    return baked


def _carve(solid: np.ndarray, box: np.ndarray, background, aerial: Dataset, volumetric: BakedRenderer,
           options: SurfaceBakeConfig, batch: int = 16) -> tuple[np.ndarray, int]:
    """``solid`` less the surface cells the aerial views see through (see :attr:`SurfaceBakeConfig.carve`), and
    how many went."""
    from nerfgym.render.surface import SurfaceRenderer

    camera = aerial.camera(0)
    field_depth = np.concatenate([volumetric.render(aerial.c2w[k:k + batch], camera)[1]
                                  for k in range(0, len(aerial.c2w), batch)])
    solid, carved = solid.copy(), 0
    for _ in range(options.carve):
        surface = surface_cells(solid)
        probe = SurfaceField(solid, np.zeros((int(surface.sum()), 3, 3), np.uint8),
                             np.zeros((*solid.shape[:2], 3), np.uint8), box, background, {})
        cells = np.argwhere(surface)
        tracer = SurfaceRenderer(probe)
        ahead, at = np.zeros(len(cells)), np.zeros(len(cells))
        for k in range(0, len(aerial.c2w), batch):
            _, depth, hit, _ = tracer.trace(aerial.c2w[k:k + batch], camera)
            mine = (hit >= 0) & (hit < 3 * len(cells))
            cell, gap = hit[mine] // 3, field_depth[k:k + batch][mine] - depth[mine]
            ahead += np.bincount(cell, gap >= options.carve_margin, minlength=len(cells))
            at += np.bincount(cell, np.abs(gap) < options.carve_margin, minlength=len(cells))
        gone = cells[(ahead > at) & (ahead >= 2)]
        if not len(gone):
            break
        solid[tuple(gone.T)] = False
        carved += len(gone)
    return solid, carved


def _columns_on(road: RoadNetwork, box: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(nx-1, ny-1) bool: the cell columns whose centres lie on ``road``'s drivable surface (a raster at the
    cells' x size: grid_shape makes them square to within a vertex)."""
    from nerfgym.town.roads import drivable_raster

    size = (box[1, :2] - box[0, :2]) / np.array(shape)
    raster = drivable_raster(road, (box[0, 0], box[0, 1], box[0, 0] + shape[0] * size[0],
                                    box[0, 1] + shape[1] * size[0]), float(size[0])).T
    out = np.zeros(shape, bool)
    w, h = min(shape[0], raster.shape[0]), min(shape[1], raster.shape[1])
    out[:w, :h] = raster[:w, :h]
    return out


def _colour_codes(raw_rgb: np.ndarray) -> np.ndarray:
    """uint8 colours of raw colour values (any shape, last axis RGB)."""
    return np.rint(255.0 / (1.0 + np.exp(-raw_rgb))).astype(np.uint8)


def street_poses(road: RoadNetwork, options: SurfaceBakeConfig) -> np.ndarray:
    """(street_views, 4, 4) car-camera c2w on ``road``'s lanes, across most of the lane, headings off the lane's
    by up to 45 deg either way (as a perturbed car sees the street)."""
    from nerfgym.cameras import CarCamera
    from nerfgym.town.roads import sample_lane_points

    rng = np.random.default_rng(options.seed)
    xy, heading = sample_lane_points(road, options.street_views, rng, lateral_share=0.8)
    yaw = heading + rng.uniform(-np.pi / 4, np.pi / 4, len(xy))
    return CarCamera().c2w(xy[:, 0], xy[:, 1], yaw)


def fit_colours(surface: SurfaceField, views, per_face: bool = True, batch: int = 64) -> None:
    """Fit ``surface``'s colours (in place) by least squares to images of it: ``views`` yields (c2w (N, 4, 4),
    camera, images (N, H, W, 3) uint8, weight). With one hit per ray and one colour per surface cell and entry
    axis, that is the weighted mean of the pixels whose ray enters that face. A face no ray enters takes its
    cell's mean over the faces seen (every face does, unless ``per_face``), and a cell none of whose faces is
    seen keeps its colour."""
    from nerfgym.render.surface import SurfaceRenderer

    tracer = SurfaceRenderer(surface)
    n_cells, n_columns = len(surface.colours), surface.ground.shape[0] * surface.ground.shape[1]
    n_faces = n_cells * 3 + n_columns
    sums, counts = np.zeros((n_faces, 3)), np.zeros(n_faces)
    for c2w, camera, images, weight in views:
        for k in range(0, len(c2w), batch):
            _, _, hit, _ = tracer.trace(c2w[k:k + batch], camera)
            seen = hit >= 0
            faces, pixels = hit[seen], images[k:k + batch][seen].astype(np.float64)
            counts += weight * np.bincount(faces, minlength=n_faces)
            for ch in range(3):
                sums[:, ch] += weight * np.bincount(faces, pixels[:, ch], minlength=n_faces)
    seen = counts[n_cells * 3:] > 0
    plane = surface.ground.reshape(-1, 3)
    plane[seen] = np.rint(sums[n_cells * 3:][seen] / counts[n_cells * 3:][seen, None]).astype(np.uint8)
    sums, counts = sums[:n_cells * 3].reshape(-1, 3, 3), counts[:n_cells * 3].reshape(-1, 3)
    cell_seen = counts.sum(1)
    cell_mean = sums.sum(1) / np.maximum(cell_seen, 1e-9)[:, None]
    face = np.where(counts[..., None] > 0, sums / np.maximum(counts, 1e-9)[..., None], cell_mean[:, None, :])
    if not per_face:
        face[:] = cell_mean[:, None, :]
    fitted = np.rint(np.clip(face, 0, 255)).astype(np.uint8)
    surface.colours[cell_seen > 0] = fitted[cell_seen > 0]
    surface.config["surface"]["faces_seen"] = int((counts > 0).sum())
    surface.config["surface"]["ground_seen"] = int(seen.sum())


def street_views(source, poses: np.ndarray, size: int, batch: int = 64):
    """What :func:`fit_colours` reads from ``source``'s renders (any renderer) at ``poses``, size x size px."""
    camera = Camera.from_fov(size, size, 90.0)
    for k in range(0, len(poses), batch):
        yield poses[k:k + batch], camera, source.render(poses[k:k + batch], camera)[0], 1.0


def _cell_mean(values: np.ndarray) -> np.ndarray:
    """(nx-1, ny-1, nz-1, C): the mean of each cell's 8 vertices of ``values`` (nx, ny, nz, C)."""
    out = np.zeros((values.shape[0] - 1, values.shape[1] - 1, values.shape[2] - 1, values.shape[3]), np.float32)
    for a, b, c in np.ndindex(2, 2, 2):
        out += values[a:a + out.shape[0], b:b + out.shape[1], c:c + out.shape[2]]
    return out / 8.0
