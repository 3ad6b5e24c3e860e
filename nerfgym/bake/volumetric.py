"""The volumetric bake: a fitted field's raw grid, quantised to a byte per value, with the distances that let
:mod:`nerfgym.render.volumetric` leap through empty space and cross thin fog in long samples.

:func:`bake_volumetric` reads a raw grid (nx, ny, nz, 4) float32 (:mod:`nerfgym.grid`'s convention) and returns
a :class:`nerfgym.scene_folder.VolumetricField` (the ``volumetric.npz`` format); floaters (dense cells not
connected to the ground) go.
"""

from __future__ import annotations

import numpy as np

from nerfgym.grid import SOLID, density
from nerfgym.scene_folder import COLOUR_RANGE, VolumetricField


def bake_volumetric(raw: np.ndarray, box: np.ndarray, step: float, background, config: dict, fog_threshold: float = 0.5,
         dense_threshold: float = SOLID, max_span: int = 16, margin: int = 4) -> VolumetricField:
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
    return VolumetricField(grid, distance_to(seen), distance_to(keep), np.asarray(box, np.float64), (lo, hi),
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
