"""Fused numba kernels of the voxel radiance field: ray marching, its backward pass, and Adam.

The grid stores raw values at its vertices, (nx, ny, nz, 4) float32: density, then RGB. A sample
at point p reads the 8 surrounding vertices by trilinear interpolation of the raw values, then
activates them ("post-activation", as DVGO does, gives sharp surfaces):

    sigma = softplus(raw_density + DENSITY_SHIFT) * DENSITY_SCALE   [1/m]
    rgb = sigmoid(raw_rgb)

Samples are spaced ``step`` metres along unit-direction rays between the ray's entry and exit of
the scene box, offset by a per-ray ``jitter`` in [0, 1). Samples in empty cells of the occupancy
grid are skipped, and a ray stops once its transmittance drops under T_MIN. What is left of the
transmittance sees the background: a sky gradient above the horizon, a constant ground colour
below it.

Why hand-written kernels: no library fuses trilinear gathers, volume rendering, its gradient and a
sparse Adam step on the CPU, and doing it in one pass is 3x faster than torch gathers here
(benchmarks/). Gradients scatter into one dense buffer per chunk of rays, so the result does not
depend on thread scheduling.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

DENSITY_SHIFT = -3.0
DENSITY_SCALE = 25.0
T_MIN = 1e-4


@njit(inline="always")
def _softplus(x):
    return x + math.log1p(math.exp(-x)) if x > 0 else math.log1p(math.exp(x))


@njit(inline="always")
def _sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


@njit(inline="always")
def _box_interval(o, d, lo, hi):
    t0, t1 = 0.0, 1e30
    for a in range(3):
        if abs(d[a]) < 1e-12:
            if o[a] < lo[a] or o[a] > hi[a]:
                return 1.0, 0.0
            continue
        ta, tb = (lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
    return t0, t1


@njit(inline="always")
def _background(d, zenith, horizon, ground, out):
    if d[2] > 0:
        e = math.sqrt(d[2])
        for c in range(3):
            out[c] = horizon[c] + (zenith[c] - horizon[c]) * e
    else:
        for c in range(3):
            out[c] = ground[c]


@njit(inline="always")
def _cell(p, lo, scale, res, a):
    """Voxel index and fraction of p along axis a (clamped into the grid)."""
    u = (p[a] - lo[a]) * scale[a]
    i = int(math.floor(u))
    i = min(max(i, 0), res[a] - 2)
    return i, min(max(u - i, 0.0), 1.0)


@njit(cache=True)
def _march(o, d, grid, occ, occ_div, lo, hi, scale, res, step, jitter, zenith, horizon, ground, rgb,
           train, target_rgb, target_depth, w_rgb, w_depth, sparsity, g_grid, mark, g_o, g_d):
    """One ray: forward, and with ``train`` the loss and a second pass that accumulates gradients.

    The loss adds ``sparsity * log(1 + 2 sigma^2)`` per visited sample (Plenoxels' Cauchy prior),
    which empties faint fog that aerial views hardly notice but long street-level rays do.
    ``rgb`` (3,) receives the colour. Returns (depth [m along the ray], opacity, loss).
    """
    t0, t1 = _box_interval(o, d, lo, hi)
    n_steps = int((t1 - t0) / step) + 1 if t1 > t0 else 0
    bg = np.empty(3)
    _background(d, zenith, horizon, ground, bg)
    p, raw, col, g_raw = np.empty(3), np.empty(4), np.empty(3), np.empty(4)
    acc_c, d_rgb = np.zeros(3), np.zeros(3)
    total_d, d_depth, loss, T = 0.0, 0.0, 0.0, 1.0
    pose = g_o.shape[0] > 0
    for pass_ in range(2 if train else 1):
        T, acc_d = 1.0, 0.0
        acc_c[:] = 0.0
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
            alpha = 1.0 - math.exp(-sigma * step)
            weight = T * alpha
            T_next = T - weight
            for ch in range(3):
                col[ch] = _sigmoid(raw[ch + 1])
                acc_c[ch] += weight * col[ch]
            acc_d += weight * t
            if pass_ == 0 and train:
                loss += sparsity * math.log1p(2.0 * sigma * sigma)
            if pass_ == 1:
                # dC/dsigma_i = step (T_{i+1} c_i - (C - C_<=i)), and likewise for the depth with t_i
                g_sigma = d_depth * step * (T_next * t - (total_d - acc_d))
                g_sigma += sparsity * 4.0 * sigma / (1.0 + 2.0 * sigma * sigma)
                for ch in range(3):
                    g_sigma += d_rgb[ch] * step * (T_next * col[ch] - (rgb[ch] - acc_c[ch]))
                    g_raw[ch + 1] = d_rgb[ch] * weight * col[ch] * (1.0 - col[ch])
                g_raw[0] = g_sigma * DENSITY_SCALE * _sigmoid(raw[0] + DENSITY_SHIFT)
                for c in range(8):
                    di, dj, dm = c & 1, (c >> 1) & 1, (c >> 2) & 1
                    wx, wy, wz = (fx if di else 1 - fx), (fy if dj else 1 - fy), (fz if dm else 1 - fz)
                    w = wx * wy * wz
                    gv = 0.0
                    for ch in range(4):
                        g_grid[i + di, j + dj, m + dm, ch] += w * g_raw[ch]
                        gv += g_raw[ch] * grid[i + di, j + dj, m + dm, ch]
                    mark[i + di, j + dj, m + dm] = 1
                    if pose:  # d(trilinear weight)/dp, for the pose refinement's ray gradients
                        sx, sy, sz = (1.0 if di else -1.0), (1.0 if dj else -1.0), (1.0 if dm else -1.0)
                        gx, gy, gz = sx * wy * wz * scale[0] * gv, wx * sy * wz * scale[1] * gv, \
                            wx * wy * sz * scale[2] * gv
                        g_o[0] += gx
                        g_o[1] += gy
                        g_o[2] += gz
                        g_d[0] += gx * t
                        g_d[1] += gy * t
                        g_d[2] += gz * t
            T = T_next
            if T < T_MIN:
                break
        if pass_ == 0:
            for ch in range(3):
                rgb[ch] = acc_c[ch] + T * bg[ch]
            total_d = acc_d
            if train:
                for ch in range(3):
                    diff = rgb[ch] - target_rgb[ch]
                    loss += w_rgb * diff * diff / 3.0
                    d_rgb[ch] = w_rgb * 2.0 * diff / 3.0
                ddiff = total_d - target_depth
                loss += w_depth * ddiff * ddiff
                d_depth = w_depth * 2.0 * ddiff
    return total_d, 1.0 - T, loss


@njit(parallel=True, cache=True)
def render_rays(origins, dirs, jitter, grid, occ, occ_div, lo, hi, step, zenith, horizon, ground,
                out_rgb, out_depth, out_acc):
    """Forward only. origins, dirs (R, 3) float64, unit dirs; outputs (R, 3), (R,), (R,)."""
    res = np.array(grid.shape[:3])
    scale = (res - 1) / (hi - lo)
    dummy_g = np.zeros((1, 1, 1, 4), dtype=np.float32)
    dummy_m = np.zeros((1, 1, 1), dtype=np.uint8)
    none, no_target = np.zeros(0), np.zeros(3)
    for r in prange(origins.shape[0]):
        rgb = np.empty(3)
        dep, acc, _ = _march(origins[r], dirs[r], grid, occ, occ_div, lo, hi, scale, res, step, jitter[r],
                             zenith, horizon, ground, rgb, False, no_target, 0.0, 0.0, 0.0, 0.0, dummy_g,
                             dummy_m, none, none)
        out_rgb[r] = rgb
        out_depth[r] = dep
        out_acc[r] = acc


@njit(parallel=True, cache=True)
def train_rays(origins, dirs, jitter, target_rgb, target_depth, w_rgb, w_depth, sparsity, grid, occ, occ_div, lo,
               hi, step, zenith, horizon, ground, grads, mark, ray_grads, out_rgb, out_depth, out_loss, out_go, out_gd):
    """Forward, loss and backward for a batch of rays.

    Loss per ray: w_rgb * mean((C - C*)^2) + w_depth * (D - D*)^2 + the sparsity prior, D the expected
    ray distance [m].
    Gradients go to ``grads[chunk]`` (the rays split evenly into ``grads.shape[0]`` chunks, each
    run by one thread) and ``mark`` flags the touched vertices. With ``ray_grads``, dL/d(origin)
    and dL/d(direction) land in out_go, out_gd (R, 3).
    """
    res = np.array(grid.shape[:3])
    scale = (res - 1) / (hi - lo)
    n_rays = origins.shape[0]
    n_chunks = grads.shape[0]
    for c in prange(n_chunks):
        for r in range(c * n_rays // n_chunks, (c + 1) * n_rays // n_chunks):
            rgb = np.empty(3)
            go = np.zeros(3 if ray_grads else 0)
            gd = np.zeros(3 if ray_grads else 0)
            dep, _, loss = _march(origins[r], dirs[r], grid, occ, occ_div, lo, hi, scale, res, step, jitter[r],
                                  zenith, horizon, ground, rgb, True, target_rgb[r], target_depth[r], w_rgb[r],
                                  w_depth[r], sparsity, grads[c], mark, go, gd)
            out_rgb[r] = rgb
            out_depth[r] = dep
            out_loss[r] = loss
            if ray_grads:
                out_go[r] = go
                out_gd[r] = gd


@njit(parallel=True, cache=True)
def adam_step(grid, m, v, grads, touched, lr, beta1, beta2, eps, step, tv, ema, ema_step, ema_decay):
    """Lazy Adam on the touched vertices (flat indices), plus total variation and a lazy EMA.

    lr, tv: (4,) per channel. ``ema_step`` holds the step each vertex's EMA was last brought up to
    date; an untouched vertex's parameter does not change, so its EMA catches up in closed form.
    """
    nx, ny, nz = grid.shape[:3]
    g_all = np.empty((touched.shape[0], 4), dtype=np.float32)
    for q in prange(touched.shape[0]):  # gradients first, from a snapshot (TV reads neighbours)
        f = touched[q]
        i, j, k = f // (ny * nz), (f // nz) % ny, f % nz
        for ch in range(4):
            g = 0.0
            for c in range(grads.shape[0]):
                g += grads[c, i, j, k, ch]
                grads[c, i, j, k, ch] = 0.0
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
        lag = ema_decay ** (step - 1 - ema_step[i, j, k])
        for ch in range(4):
            x = grid[i, j, k, ch]
            ema[i, j, k, ch] = x + lag * (ema[i, j, k, ch] - x)  # catch up to step - 1
            g = g_all[q, ch]
            m[i, j, k, ch] = beta1 * m[i, j, k, ch] + (1 - beta1) * g
            v[i, j, k, ch] = beta2 * v[i, j, k, ch] + (1 - beta2) * g * g
            x -= lr[ch] * (m[i, j, k, ch] / bc1) / (math.sqrt(v[i, j, k, ch] / bc2) + eps)
            grid[i, j, k, ch] = x
            ema[i, j, k, ch] = ema_decay * ema[i, j, k, ch] + (1 - ema_decay) * x
        ema_step[i, j, k] = step


@njit(parallel=True, cache=True)
def finish_ema(grid, ema, ema_step, step, ema_decay):
    """Bring every vertex's lazy EMA up to ``step``."""
    nx, ny, nz = grid.shape[:3]
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                lag = ema_decay ** (step - ema_step[i, j, k])
                for ch in range(4):
                    x = grid[i, j, k, ch]
                    ema[i, j, k, ch] = x + lag * (ema[i, j, k, ch] - x)
                ema_step[i, j, k] = step


@njit(parallel=True, cache=True)
def occupancy(grid, div, threshold):
    """(ceil((nx-1)/div), ...) bool: cells whose vertices' largest density exceeds ``threshold`` [1/m]."""
    nx, ny, nz = grid.shape[:3]
    ox, oy, oz = (nx - 2) // div + 1, (ny - 2) // div + 1, (nz - 2) // div + 1
    occ = np.zeros((ox, oy, oz), dtype=np.bool_)
    raw_thr = math.log(math.expm1(threshold / DENSITY_SCALE)) - DENSITY_SHIFT
    for a in prange(ox):
        for b in range(oy):
            for c in range(oz):
                best = -1e30
                for i in range(a * div, min((a + 1) * div + 1, nx)):
                    for j in range(b * div, min((b + 1) * div + 1, ny)):
                        for k in range(c * div, min((c + 1) * div + 1, nz)):
                            best = max(best, grid[i, j, k, 0])
                occ[a, b, c] = best > raw_thr
    return occ
