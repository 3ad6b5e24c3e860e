"""Fused numba kernels of the voxel radiance field: ray marching and its backward pass (the sparse optimiser and the
bookkeeping that follows the touched vertices are in :mod:`nerfgym.field.sparse_kernels`, the dense passes that keep
the grid in :mod:`nerfgym.field.grid_kernels`).

The grid stores raw values at its vertices, (nx, ny, nz, 4) float32, in the convention of
:mod:`nerfgym.grid` (density then RGB, interpolated raw, then activated). Samples are spaced ``step``
along unit-direction rays between the ray's entry and exit of the scene box, offset by a
per-ray ``jitter`` in [0, 1). Samples in empty cells of the occupancy grid are skipped, and a ray
stops once its transmittance drops under T_MIN; what is left of it sees the grid's background.
Lengths are in one unit throughout and densities per that unit: the field's scene unit
(:mod:`nerfgym.field.units`), which is the metre at scale 1 and in the docstrings below.

Why hand-written kernels: no library fuses trilinear gathers, volume rendering, its gradient and a
sparse Adam step on the CPU. Gradients scatter into one dense buffer, from chunks of rays that touch disjoint
vertices (:func:`ray_chunks`), so the result does not depend on thread scheduling.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from nerfgym.field.sparse_kernels import BRICK_SHIFT
from nerfgym.grid import DENSITY_SCALE, DENSITY_SHIFT, background, box_interval

T_MIN = 1e-4
FREE_T = 0.9  # a sample crossed with more transmittance left than this is free space (free-space evidence)


@njit(inline="always")
def _softplus(x):
    return x + math.log1p(math.exp(-x)) if x > 0 else math.log1p(math.exp(x))


@njit(inline="always")
def _sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


@njit(inline="always")
def _cell(p, lo, scale, res, a):
    """Voxel index and fraction of p along axis a (clamped into the grid)."""
    u = (p[a] - lo[a]) * scale[a]
    i = int(math.floor(u))
    i = min(max(i, 0), res[a] - 2)
    return i, min(max(u - i, 0.0), 1.0)


@njit(cache=True)
def _march(o, d, grid, occ, occ_div, lo, hi, scale, res, step, jitter, zenith, horizon, ground, rgb,
           train, target_rgb, target_depth, w_rgb, w_depth, priors, g_grid, mark, bricks, g_o, g_d, free):
    """One ray: forward, and with ``train`` the loss and a second pass that accumulates gradients.

    ``priors`` = (sparsity, free, margin). The loss adds ``sparsity * log(1 + 2 sigma^2)`` per visited sample
    (Plenoxels' Cauchy prior), which empties faint fog that aerial views hardly notice but long street-level rays
    do; and, on a ray with a depth target (``w_depth`` > 0), ``free * w_depth * sigma * step`` per sample more than
    ``margin`` [m] in front of the target (a line-of-sight prior: the ray's road point is the first thing on it, so
    what lies in front is air; the expected-depth term alone pulls density in anywhere while the ray is clear).
    ``rgb`` (3,) receives the colour. Returns (depth [m along the ray], opacity, loss).

    With a ``free`` count grid (nx, ny, nz) (else empty), a ray that ends opaque (> 0.5) counts, at the vertex
    nearest each sample it crosses while still unblocked (transmittance after it above FREE_T), one crossing
    of free space: the evidence that :meth:`VoxelField.carve_free_space` empties.
    """
    sparsity = priors[0]
    free_w = priors[1] * w_depth if w_depth > 0 else 0.0
    free_until = target_depth - priors[2]
    t0, t1 = box_interval(o[0], o[1], o[2], d[0], d[1], d[2], lo, hi)
    n_steps = int((t1 - t0) / step) + 1 if t1 > t0 else 0
    bg = np.empty(3)
    bg[0], bg[1], bg[2] = background(d[2], zenith, horizon, ground)
    p, raw = np.empty(3), np.empty(4)
    # the samples that contributed, kept for the backward pass: i, j, m, fx, fy, fz, t, raw density, rgb
    kept = np.empty((n_steps if train else 0, 11))
    n_kept = 0
    acc_c = np.zeros(3)
    acc_d, loss, T = 0.0, 0.0, 1.0
    for k in range(n_steps):
        t = t0 + (k + jitter) * step
        if t > t1:
            break
        for a in range(3):
            p[a] = o[a] + t * d[a]
        i, fx = _cell(p, lo, scale, res, 0)
        j, fy = _cell(p, lo, scale, res, 1)
        m, fz = _cell(p, lo, scale, res, 2)
        if not occ[i // occ_div, j // occ_div, m // occ_div]:
            continue
        raw[:] = 0.0
        for c in range(8):
            di, dj, dm = c & 1, (c >> 1) & 1, (c >> 2) & 1
            w = (fx if di else 1 - fx) * (fy if dj else 1 - fy) * (fz if dm else 1 - fz)
            for ch in range(4):
                raw[ch] += w * grid[i + di, j + dj, m + dm, ch]
        sigma = _softplus(raw[0] + DENSITY_SHIFT) * DENSITY_SCALE
        weight = T * (1.0 - math.exp(-sigma * step))
        for ch in range(3):
            acc_c[ch] += weight * _sigmoid(raw[ch + 1])
        acc_d += weight * t
        if train:
            loss += sparsity * math.log1p(2.0 * sigma * sigma)
            if t < free_until:
                loss += free_w * sigma * step
            row = kept[n_kept]
            row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7] = i, j, m, fx, fy, fz, t, raw[0]
            for ch in range(3):
                row[8 + ch] = _sigmoid(raw[ch + 1])
            n_kept += 1
        T -= weight
        if T < T_MIN:
            break
    for ch in range(3):
        rgb[ch] = acc_c[ch] + T * bg[ch]
    total_d = acc_d
    if not train:
        return total_d, 1.0 - T, loss

    d_rgb = np.empty(3)
    for ch in range(3):
        diff = rgb[ch] - target_rgb[ch]
        loss += w_rgb * diff * diff / 3.0
        d_rgb[ch] = w_rgb * 2.0 * diff / 3.0
    ddiff = total_d - target_depth
    loss += w_depth * ddiff * ddiff
    d_depth = w_depth * 2.0 * ddiff
    pose = g_o.shape[0] > 0
    count_free = free.shape[0] > 0 and T < 0.5
    g_raw = np.empty(4)
    T, acc_d = 1.0, 0.0
    acc_c[:] = 0.0
    for q in range(n_kept):
        row = kept[q]
        i, j, m = int(row[0]), int(row[1]), int(row[2])
        fx, fy, fz, t = row[3], row[4], row[5], row[6]
        sigma = _softplus(row[7] + DENSITY_SHIFT) * DENSITY_SCALE
        weight = T * (1.0 - math.exp(-sigma * step))
        T_next = T - weight
        if count_free and T_next > FREE_T:
            vi, vj, vm = i + int(fx >= 0.5), j + int(fy >= 0.5), m + int(fz >= 0.5)
            if free[vi, vj, vm] < 65535:
                free[vi, vj, vm] += 1
        for ch in range(3):
            acc_c[ch] += weight * row[8 + ch]
        acc_d += weight * t
        # dC/dsigma_i = step (T_{i+1} c_i - (C - C_<=i)), and likewise for the depth with t_i
        g_sigma = d_depth * step * (T_next * t - (total_d - acc_d))
        g_sigma += sparsity * 4.0 * sigma / (1.0 + 2.0 * sigma * sigma)
        if t < free_until:
            g_sigma += free_w * step
        for ch in range(3):
            col = row[8 + ch]
            g_sigma += d_rgb[ch] * step * (T_next * col - (rgb[ch] - acc_c[ch]))
            g_raw[ch + 1] = d_rgb[ch] * weight * col * (1.0 - col)
        g_raw[0] = g_sigma * DENSITY_SCALE * _sigmoid(row[7] + DENSITY_SHIFT)
        for c in range(8):
            di, dj, dm = c & 1, (c >> 1) & 1, (c >> 2) & 1
            wx, wy, wz = (fx if di else 1 - fx), (fy if dj else 1 - fy), (fz if dm else 1 - fz)
            w = wx * wy * wz
            for ch in range(4):
                g_grid[i + di, j + dj, m + dm, ch] += w * g_raw[ch]
            mark[i + di, j + dj, m + dm] = 1
            bricks[(i + di) >> BRICK_SHIFT, (j + dj) >> BRICK_SHIFT, (m + dm) >> BRICK_SHIFT] = 1
            if pose:  # d(trilinear weight)/dp, for the pose refinement's ray gradients
                gv = 0.0
                for ch in range(4):
                    gv += g_raw[ch] * grid[i + di, j + dj, m + dm, ch]
                sx, sy, sz = (1.0 if di else -1.0), (1.0 if dj else -1.0), (1.0 if dm else -1.0)
                gx, gy, gz = sx * wy * wz * scale[0] * gv, wx * sy * wz * scale[1] * gv, wx * wy * sz * scale[2] * gv
                g_o[0] += gx
                g_o[1] += gy
                g_o[2] += gz
                g_d[0] += gx * t
                g_d[1] += gy * t
                g_d[2] += gz * t
        T = T_next
    return total_d, 1.0 - T, loss


@njit(parallel=True, cache=True)
def render_rays(origins, dirs, jitter, grid, occ, occ_div, lo, hi, step, zenith, horizon, ground,
                out_rgb, out_depth, out_acc):
    """Forward only. origins, dirs (R, 3) float64, unit dirs; outputs (R, 3), (R,), (R,)."""
    res = np.array(grid.shape[:3])
    scale = (res - 1) / (hi - lo)
    dummy_g = np.zeros((1, 1, 1, 4), dtype=np.float32)
    dummy_m = np.zeros((1, 1, 1), dtype=np.uint8)
    none, no_target, no_priors = np.zeros(0), np.zeros(3), np.zeros(3)
    no_free = np.zeros((0, 0, 0), np.uint16)
    for r in prange(origins.shape[0]):
        rgb = np.empty(3)
        dep, acc, _ = _march(origins[r], dirs[r], grid, occ, occ_div, lo, hi, scale, res, step, jitter[r],
                             zenith, horizon, ground, rgb, False, no_target, 0.0, 0.0, 0.0, no_priors, dummy_g,
                             dummy_m, dummy_m, none, none, no_free)
        out_rgb[r] = rgb
        out_depth[r] = dep
        out_acc[r] = acc


@njit(cache=True)
def ray_chunks(origins, dirs, lo, hi, res, n_chunks):
    """Split a batch of rays so that the chunks of one phase touch disjoint vertices: (order (R,), the rays grouped;
    starts (3, n_chunks + 1), where each phase's chunks begin in ``order``).

    Phase 0 cuts the grid along x at the quantiles of the rays' mid-x into ``n_chunks`` slabs and takes each ray that
    stays inside one slab (over the vertices its samples can reach, from where it enters to where it leaves the box);
    phase 1 does the same along y with the rays left; phase 2 holds what is left still, as one chunk. Aerial rays
    are short across the box, so nearly all fall in phase 0. It depends on the rays only, never on the threads.
    """
    n = origins.shape[0]
    scale = (res - 1) / (hi - lo)
    span = np.zeros((n, 4), np.int64)  # first and last vertex along x, then y, a ray's samples can touch
    for r in range(n):
        t0, t1 = box_interval(origins[r, 0], origins[r, 1], origins[r, 2], dirs[r, 0], dirs[r, 1], dirs[r, 2], lo, hi)
        if t1 <= t0:
            continue  # no sample: touches nothing
        for a in range(2):
            u0 = (origins[r, a] + t0 * dirs[r, a] - lo[a]) * scale[a]
            u1 = (origins[r, a] + t1 * dirs[r, a] - lo[a]) * scale[a]
            span[r, 2 * a] = min(max(int(math.floor(min(u0, u1))), 0), res[a] - 2)
            span[r, 2 * a + 1] = min(max(int(math.floor(max(u0, u1))), 0), res[a] - 2) + 1
    phase, chunk = np.full(n, 2, np.int64), np.zeros(n, np.int64)
    for a in range(2):
        left = np.flatnonzero(phase == 2)
        if len(left) == 0:
            break
        mids = np.sort(span[left, 2 * a] + span[left, 2 * a + 1])  # twice the mid vertex
        bounds = np.empty(n_chunks + 1, np.int64)
        bounds[0], bounds[n_chunks] = 0, res[a]
        for c in range(1, n_chunks):
            bounds[c] = mids[c * len(left) // n_chunks] // 2
        for r in left:
            for c in range(n_chunks):
                if bounds[c] <= span[r, 2 * a] and span[r, 2 * a + 1] < bounds[c + 1]:
                    phase[r], chunk[r] = a, c
                    break
    key = phase * n_chunks + chunk
    order = np.argsort(key, kind="mergesort")  # stable: a chunk's rays in their batch order
    first = np.zeros(3 * n_chunks + 1, np.int64)  # where each key's rays begin in order
    first[1:] = np.cumsum(np.bincount(key, minlength=3 * n_chunks))
    starts = np.empty((3, n_chunks + 1), np.int64)
    for p in range(3):
        starts[p] = first[p * n_chunks:(p + 1) * n_chunks + 1]
    return order, starts


@njit(parallel=True, cache=True)
def train_rays(origins, dirs, jitter, target_rgb, target_depth, w_rgb, w_depth, priors, grid, occ, occ_div, lo,
               hi, step, zenith, horizon, ground, n_chunks, grads, mark, bricks, ray_grads, out_rgb, out_depth,
               out_loss, out_go, out_gd, free):
    """Forward, loss and backward for a batch of rays.

    Loss per ray: w_rgb * mean((C - C*)^2) + w_depth * (D - D*)^2 + the priors (``priors`` = (sparsity, free,
    margin), see :func:`_march`), D the expected ray distance [m].
    Gradients go to the one buffer ``grads`` (nx, ny, nz, 4): the rays are split into ``n_chunks`` chunks per phase
    that touch disjoint vertices (:func:`ray_chunks`), each chunk run by one thread in its rays' order, the phases one
    after another, so that the sums do not depend on thread scheduling. ``mark`` flags the touched vertices and
    ``bricks`` their bricks (:func:`nerfgym.field.sparse_kernels.take_marked` gathers them). With ``ray_grads``,
    dL/d(origin) and dL/d(direction) land in out_go, out_gd (R, 3). With ``free`` (n_chunks, nx, ny, nz) uint16
    (else (n_chunks, 0, 0, 0)), each chunk counts its rays' free-space crossings (:func:`_march`).
    """
    res = np.array(grid.shape[:3])
    scale = (res - 1) / (hi - lo)
    order, starts = ray_chunks(origins, dirs, lo, hi, res, n_chunks)
    for p in range(3):
        for c in prange(n_chunks):
            for q in range(starts[p, c], starts[p, c + 1]):
                r = order[q]
                rgb = np.empty(3)
                go = np.zeros(3 if ray_grads else 0)
                gd = np.zeros(3 if ray_grads else 0)
                dep, _, loss = _march(origins[r], dirs[r], grid, occ, occ_div, lo, hi, scale, res, step, jitter[r],
                                      zenith, horizon, ground, rgb, True, target_rgb[r], target_depth[r], w_rgb[r],
                                      w_depth[r], priors, grads, mark, bricks, go, gd, free[c])
                out_rgb[r] = rgb
                out_depth[r] = dep
                out_loss[r] = loss
                if ray_grads:
                    out_go[r] = go
                    out_gd[r] = gd
