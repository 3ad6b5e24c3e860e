"""Numba kernels of the voxel field's step that follow the vertices a step touched, not the grid's size: the gather
of the touched vertices, the lazy Adam on them (which brings their moving average up to date before it changes
them), and the occupancy (and its dilation) of the cells whose vertices changed. Written here for the reason
:mod:`nerfgym.field.voxel_kernels` gives.

The grid (nx, ny, nz, 4) is cut into bricks of 4 x 4 x 4 vertices (``BRICK_SHIFT``): the backward pass marks each
vertex it touches and its brick (:func:`brick_shape` bricks), so that finding the touched vertices scans the marked
bricks only (and lists them in memory order, as a scan of the whole grid would), and the occupancy grid is kept per
brick.

The moving average is exact and lazy. Every ``ema_every`` steps the dense average would do ema += w (grid - ema)
everywhere. A vertex only changes when a step touches it, so between two touches each of those updates saw the
same value, and n of them at once are ema = grid + (ema - grid) (1 - w)^n: :func:`adam_step` applies that to a
vertex before it changes it, and :func:`ema_catch_up` to every vertex before the average is read. ``ema_k`` (per
vertex) counts the updates a vertex's average holds.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# a brick is 2**BRICK_SHIFT vertices along each axis. voxel_kernels inlines it into numba's on-disk cache, which
# watches its own file only: after changing it, delete the *.nbi / *.nbc files in nerfgym/field/__pycache__.
BRICK_SHIFT = 2


def brick_shape(shape: tuple[int, ...]) -> tuple[int, int, int]:
    """Bricks along each axis of a grid of ``shape`` (nx, ny, nz[, ...]) vertices."""
    return tuple(((n - 1) >> BRICK_SHIFT) + 1 for n in shape[:3])  # type: ignore[return-value]


@njit(parallel=True, cache=True)
def take_marked(mark, bricks):
    """(flat indices of the marked vertices, sorted; flat indices of the marked bricks, sorted): the non-zero entries
    of ``mark`` (nx, ny, nz) inside the non-zero bricks of ``bricks`` (:func:`brick_shape`), found by scanning those
    bricks only. Both are reset to 0. Sorted, so that the optimiser walks the grid in memory order."""
    nx, ny, nz = mark.shape
    bx, by, bz = bricks.shape
    rows = np.zeros((bx, by), np.bool_)  # some brick of the row (a, b, :) is marked
    counts, brick_counts = np.zeros(bx, np.int64), np.zeros(bx, np.int64)
    for a in prange(bx):
        c, cb = 0, 0
        for b in range(by):
            for e in range(bz):
                if bricks[a, b, e]:
                    rows[a, b] = True
                    cb += 1
                    for i in range(a << BRICK_SHIFT, min((a + 1) << BRICK_SHIFT, nx)):
                        for j in range(b << BRICK_SHIFT, min((b + 1) << BRICK_SHIFT, ny)):
                            for k in range(e << BRICK_SHIFT, min((e + 1) << BRICK_SHIFT, nz)):
                                c += mark[i, j, k] != 0
        counts[a], brick_counts[a] = c, cb
    starts, brick_starts = np.zeros(bx + 1, np.int64), np.zeros(bx + 1, np.int64)
    starts[1:], brick_starts[1:] = np.cumsum(counts), np.cumsum(brick_counts)
    out, out_bricks = np.empty(starts[bx], np.int64), np.empty(brick_starts[bx], np.int64)
    for a in prange(bx):
        q = starts[a]
        for i in range(a << BRICK_SHIFT, min((a + 1) << BRICK_SHIFT, nx)):  # in memory order: i, j, then k
            for b in range(by):
                if not rows[a, b]:
                    continue
                for j in range(b << BRICK_SHIFT, min((b + 1) << BRICK_SHIFT, ny)):
                    for e in range(bz):
                        if bricks[a, b, e]:
                            for k in range(e << BRICK_SHIFT, min((e + 1) << BRICK_SHIFT, nz)):
                                if mark[i, j, k]:
                                    out[q] = (i * ny + j) * nz + k
                                    mark[i, j, k] = 0
                                    q += 1
        qb = brick_starts[a]
        for b in range(by):
            for e in range(bz):
                if bricks[a, b, e]:
                    bricks[a, b, e] = 0
                    out_bricks[qb] = (a * by + b) * bz + e
                    qb += 1
    return out, out_bricks


@njit(parallel=True, cache=True)
def adam_step(grid, m, v, grads, touched, lr, beta1, beta2, eps, step, tv, ema, ema_k, count, keep):
    """Lazy Adam on the touched vertices (flat indices), plus total variation. lr, tv: (4,) per channel. The
    gradient buffer (nx, ny, nz, 4) is read and cleared there. Each vertex's moving average ``ema`` is first brought
    up to ``count`` updates (``ema_k``, ``keep``: :func:`ema_catch_up`), with the value the updates it missed saw."""
    nx, ny, nz = grid.shape[:3]
    g_all = np.empty((touched.shape[0], 4), dtype=np.float32)
    for q in prange(touched.shape[0]):  # gradients first, from a snapshot (TV reads neighbours)
        f = touched[q]
        i, j, k = f // (ny * nz), (f // nz) % ny, f % nz
        for ch in range(4):
            g = grads[i, j, k, ch]
            grads[i, j, k, ch] = 0.0
            if tv[ch] > 0:
                x = grid[i, j, k, ch]
                lap = 0.0
                if i > 0:
                    lap += x - grid[i - 1, j, k, ch]
                if i < nx - 1:
                    lap += x - grid[i + 1, j, k, ch]
                if j > 0:
                    lap += x - grid[i, j - 1, k, ch]
                if j < ny - 1:
                    lap += x - grid[i, j + 1, k, ch]
                if k > 0:
                    lap += x - grid[i, j, k - 1, ch]
                if k < nz - 1:
                    lap += x - grid[i, j, k + 1, ch]
                g += tv[ch] * 2.0 * lap
            g_all[q, ch] = g
    bc1 = 1.0 - beta1**step
    bc2 = 1.0 - beta2**step
    for q in prange(touched.shape[0]):
        f = touched[q]
        i, j, k = f // (ny * nz), (f // nz) % ny, f % nz
        _catch_up(grid, ema, ema_k, i, j, k, count, keep)
        for ch in range(4):
            g = g_all[q, ch]
            m[i, j, k, ch] = beta1 * m[i, j, k, ch] + (1 - beta1) * g
            v[i, j, k, ch] = beta2 * v[i, j, k, ch] + (1 - beta2) * g * g
            grid[i, j, k, ch] -= lr[ch] * (m[i, j, k, ch] / bc1) / (math.sqrt(v[i, j, k, ch] / bc2) + eps)


@njit(inline="always")
def _catch_up(grid, ema, ema_k, i, j, k, count, keep):
    """The moving average of vertex (i, j, k) brought up to ``count`` updates, each of which keeps ``keep`` of it."""
    n = count - ema_k[i, j, k]
    if n > 0:
        ema_k[i, j, k] = count
        factor = np.float32(keep**n)
        for ch in range(4):
            x = grid[i, j, k, ch]
            ema[i, j, k, ch] = x + (ema[i, j, k, ch] - x) * factor


@njit(parallel=True, cache=True)
def ema_catch_up(grid, ema, ema_k, count, keep):
    """Bring the moving average of every vertex up to ``count`` updates, each of which keeps ``keep`` (1 - w) of the
    average: ema = grid + (ema - grid) keep^n for the n updates a vertex misses."""
    nx, ny, nz = grid.shape[:3]
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                _catch_up(grid, ema, ema_k, i, j, k, count, keep)


@njit(inline="always")
def _any_brick(flags, i0, i1, j0, j1, k0, k1):
    """Whether a brick holding one of the vertices [i0, i1) x [j0, j1) x [k0, k1) is flagged."""
    for a in range(i0 >> BRICK_SHIFT, ((i1 - 1) >> BRICK_SHIFT) + 1):
        for b in range(j0 >> BRICK_SHIFT, ((j1 - 1) >> BRICK_SHIFT) + 1):
            for c in range(k0 >> BRICK_SHIFT, ((k1 - 1) >> BRICK_SHIFT) + 1):
                if flags[a, b, c]:
                    return True
    return False


@njit(parallel=True, cache=True)
def occupancy(grid, occ_raw, occ, changed, div, raw_threshold):
    """Update the occupancy grid in place where the bricks ``changed`` (:func:`brick_shape` bool) hold one of a cell's
    vertices: ``occ_raw`` (ceil((nx-1)/div), ...) bool, a cell occupied when its vertices' largest raw density
    exceeds ``raw_threshold`` (:func:`nerfgym.grid.raw_density` of a density [1/m]); and ``occ``, that dilated by one
    cell along each axis (``scipy.ndimage.binary_dilation``'s default), in those cells and their neighbours.
    ``changed`` all true: every cell."""
    nx, ny, nz = grid.shape[:3]
    ox, oy, oz = occ_raw.shape
    redo = np.zeros((ox, oy, oz), np.bool_)
    for a in prange(ox):
        i0, i1 = a * div, min((a + 1) * div + 1, nx)
        for b in range(oy):
            j0, j1 = b * div, min((b + 1) * div + 1, ny)
            for c in range(oz):
                k0, k1 = c * div, min((c + 1) * div + 1, nz)
                if not _any_brick(changed, i0, i1, j0, j1, k0, k1):
                    continue
                redo[a, b, c] = True
                best = -1e30
                for i in range(i0, i1):
                    for j in range(j0, j1):
                        for k in range(k0, k1):
                            best = max(best, grid[i, j, k, 0])
                occ_raw[a, b, c] = best > raw_threshold
    for a in prange(ox):
        for b in range(oy):
            for c in range(oz):
                if not (redo[a, b, c] or (a > 0 and redo[a - 1, b, c]) or (a < ox - 1 and redo[a + 1, b, c])
                        or (b > 0 and redo[a, b - 1, c]) or (b < oy - 1 and redo[a, b + 1, c])
                        or (c > 0 and redo[a, b, c - 1]) or (c < oz - 1 and redo[a, b, c + 1])):
                    continue
                occ[a, b, c] = (occ_raw[a, b, c] or (a > 0 and occ_raw[a - 1, b, c])
                                or (a < ox - 1 and occ_raw[a + 1, b, c]) or (b > 0 and occ_raw[a, b - 1, c])
                                or (b < oy - 1 and occ_raw[a, b + 1, c]) or (c > 0 and occ_raw[a, b, c - 1])
                                or (c < oz - 1 and occ_raw[a, b, c + 1]))
