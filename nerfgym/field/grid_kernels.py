"""Numba kernels that pass over the voxel radiance field's whole grid (:mod:`nerfgym.field.voxel`) every 64 steps of
its finest stage: the column passes (the air cleared above the topmost surface, the interiors under roofs filled).
The grid is (nx, ny, nz, 4) float32 raw values, density first (:mod:`nerfgym.grid`). Written here for
the reason :mod:`nerfgym.field.voxel_kernels` gives.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(inline="always")
def _top(grid, i, j, solid):
    """Index of the topmost vertex of column (i, j) whose raw density is over ``solid``; -1 if none."""
    for k in range(grid.shape[2] - 1, -1, -1):
        if grid[i, j, k, 0] > solid:
            return k
    return -1


@njit(parallel=True, cache=True)
def clear_air(grid, solid, haze, floor):
    """Set raw density to ``floor`` where it is under ``haze`` above the topmost vertex over ``solid`` (raw
    values) of its column, in place; returns how many vertices were cleared."""
    nx, ny, nz = grid.shape[:3]
    count = np.zeros(nx, np.int64)
    for i in prange(nx):
        for j in range(ny):
            top = _top(grid, i, j, solid)
            for k in range(top + 2, nz):
                x = grid[i, j, k, 0]
                if floor < x < haze:
                    grid[i, j, k, 0] = floor
                    count[i] += 1
    return count.sum()


@njit(parallel=True, cache=True)
def column_tops(grid, solid):
    """(nx, ny) int64: each column's topmost vertex index with raw density over ``solid``; -1 where none."""
    nx, ny = grid.shape[:2]
    out = np.empty((nx, ny), np.int64)
    for i in prange(nx):
        for j in range(ny):
            out[i, j] = _top(grid, i, j, solid)
    return out


@njit(parallel=True, cache=True)
def fill_interiors(grid, solid, ground, columns):
    """Make solid what lies under the topmost surface of the columns ``columns`` (nx, ny) bool marks, in place:
    the raw density of their vertices from index ``ground`` up to their topmost one over ``solid`` (a raw
    value) rises to the column's largest. Returns how many vertices it raised."""
    nx, ny = grid.shape[:2]
    count = np.zeros(nx, np.int64)
    for i in prange(nx):
        for j in range(ny):
            if not columns[i, j]:
                continue
            top = _top(grid, i, j, solid)
            peak = grid[i, j, 0, 0]
            for k in range(top + 1):
                peak = max(peak, grid[i, j, k, 0])
            for k in range(max(ground, 0), top):
                if grid[i, j, k, 0] < peak:
                    grid[i, j, k, 0] = peak
                    count[i] += 1
    return count.sum()
