"""The env's ``renderer="volumetric"``: the volumetric bake (:class:`nerfgym.scene_folder.VolumetricField`),
ray-marched.

The bake holds, at the vertices of a grid spanning the scene box, the field's raw density and colour (the
convention of :mod:`nerfgym.grid`), each quantised to one byte, plus each cell's distance to the nearest seen
and the nearest dense cell, so that rays leap through empty space and take long samples through thin fog.
:func:`nerfgym.bake.bake_volumetric` makes one from a fitted field.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from nerfgym.cameras import Camera
from nerfgym.grid import background, box_interval, camera_ray, density
from nerfgym.scene_folder import COLOUR_RANGE, VolumetricField

SPAN_ALPHA = 0.05  # a long sample through fog absorbs at most about this much
T_MIN = 1e-3  # transmittance under which a ray stops: invisible in a uint8 image


@njit(inline="always")
def _trilinear_density(grid, i, j, m, fx, fy, fz):
    c00 = grid[i, j, m, 0] * (1 - fz) + grid[i, j, m + 1, 0] * fz
    c01 = grid[i, j + 1, m, 0] * (1 - fz) + grid[i, j + 1, m + 1, 0] * fz
    c10 = grid[i + 1, j, m, 0] * (1 - fz) + grid[i + 1, j, m + 1, 0] * fz
    c11 = grid[i + 1, j + 1, m, 0] * (1 - fz) + grid[i + 1, j + 1, m + 1, 0] * fz
    return (c00 * (1 - fy) + c01 * fy) * (1 - fx) + (c10 * (1 - fy) + c11 * fy) * fx


TABLE = 4096  # entries of the lookup tables over the code range 0..255


def _tables(density_range: tuple[float, float], step: float) -> tuple[np.ndarray, np.ndarray]:
    """Activations as lookup tables over interpolated codes: sigma * step, and sigmoid(raw colour).

    Interpolation still happens on the raw values (post-activation, as the field renders); only the
    activation is tabulated, which saves a log and three exps per sample.
    """
    code = np.linspace(0.0, 255.0, TABLE + 1)
    d_lo, d_hi = density_range
    optical = density(d_lo + code * (d_hi - d_lo) / 255.0) * step
    colour = 1.0 / (1.0 + np.exp(-(code * 2 * COLOUR_RANGE / 255.0 - COLOUR_RANGE)))
    return optical, colour


@njit(inline="always")
def _lookup(table, code):
    u = code * (TABLE / 255.0)
    i = min(int(u), TABLE - 1)
    f = u - i
    return table[i] * (1.0 - f) + table[i + 1] * f


def column_distance(empty: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(nx-1, ny-1, nz-1) uint8: each cell's horizontal distance [cells] to the nearest column that is seen
    at its height or above. Near the ground, where the isotropic distance is a cell or two, a ray running
    level or upwards may still leap that far; one running down, until it leaves the cell's layer."""
    from scipy import ndimage

    seen = empty == 0
    above = np.flip(np.logical_or.accumulate(np.flip(seen, 2), 2), 2)  # seen at this height or above
    cell = (np.asarray(box[1], float) - np.asarray(box[0], float)) / np.array(empty.shape)
    out = np.full(empty.shape, 255, np.uint8)
    for m in range(empty.shape[2]):
        if above[:, :, m].any():
            d = ndimage.distance_transform_edt(~above[:, :, m], sampling=cell[:2]) / cell[:2].min()
            out[:, :, m] = np.minimum(d, 255)
    return out


@njit(parallel=True, cache=True, fastmath=True)
def _render(c2w, dirs_cam, grid, empty, column, dense, lo, hi, step, max_span, optical, colour, zenith, horizon, ground,
            out_rgb, out_depth):
    """Render every pixel of every camera. c2w (N, 4, 4); dirs_cam (P, 3) camera-frame, z = -1;
    out_rgb (N, P, 3) uint8; out_depth (N, P) float32 (camera z, inf where the ray's opacity < 0.5).

    ``optical`` and ``colour`` map an interpolated code (0..255) to the optical depth of one step and to
    a colour channel (see :func:`_tables`). Scalar code only: an array allocated per ray or per sample
    would cost more than the sample."""
    n_cam, n_pix = out_depth.shape
    nx, ny, nz = grid.shape[0], grid.shape[1], grid.shape[2]
    sx, sy, sz = (nx - 1) / (hi[0] - lo[0]), (ny - 1) / (hi[1] - lo[1]), (nz - 1) / (hi[2] - lo[2])
    cell = 1.0 / max(sx, sy, sz)  # the shortest cell edge [m]
    diag = math.sqrt(1 / sx**2 + 1 / sy**2 + 1 / sz**2)  # a cell's diagonal [m]
    cell_xy, diag_xy = 1.0 / max(sx, sy), math.sqrt(1 / sx**2 + 1 / sy**2)
    for r in prange(n_cam * n_pix):
        n, q = r // n_pix, r % n_pix
        ox, oy, oz, dx, dy, dz, norm = camera_ray(c2w, dirs_cam, n, q)
        hxy = math.sqrt(dx * dx + dy * dy)
        t0, t1 = box_interval(ox, oy, oz, dx, dy, dz, lo, hi)
        T, acc_r, acc_g, acc_b, acc_d = 1.0, 0.0, 0.0, 0.0, 0.0
        k = 0  # samples at t0 + (k + 0.5) step, as the field's own renderer takes them
        n_steps = int((t1 - t0) / step) + 1 if t1 > t0 else 0
        while k < n_steps:
            t = t0 + (k + 0.5) * step
            if t > t1:
                break
            ux, uy, uz = (ox + t * dx - lo[0]) * sx, (oy + t * dy - lo[1]) * sy, (oz + t * dz - lo[2]) * sz
            i = min(max(int(ux), 0), nx - 2)
            j = min(max(int(uy), 0), ny - 2)
            m = min(max(int(uz), 0), nz - 2)
            dist = empty[i, j, m]
            if dist > 0:  # nothing seen within dist cells less both cells' half diagonals: leap
                leap = dist * cell - diag
                col = column[i, j, m]
                if col > dist and hxy > 1e-6:  # or as far as nothing is seen level with or above the ray
                    level = (col * cell_xy - diag_xy) / hxy
                    if dz < 0:
                        level = min(level, (oz + t * dz - lo[2] - m / sz) / -dz)
                    leap = max(leap, level)
                k += max(1, int(leap / step))
                continue
            near_dense = dense[i, j, m]
            fx, fy, fz = min(max(ux - i, 0.0), 1.0), min(max(uy - j, 0.0), 1.0), min(max(uz - m, 0.0), 1.0)
            tau = _lookup(optical, _trilinear_density(grid, i, j, m, fx, fy, fz))
            span = 1
            if near_dense > 0:  # no dense cell within near_dense cells: in thin fog, one long sample
                span = min(max_span, int((near_dense * cell - diag) / step), int(SPAN_ALPHA / max(tau, 1e-9)))
                span = max(span, 1)
            k += span
            alpha = 1.0 - math.exp(-tau * span)
            if alpha < 1e-5:
                continue
            w = T * alpha
            cr, cg, cb = 0.0, 0.0, 0.0
            for c in range(8):
                di, dj, dm = c & 1, (c >> 1) & 1, (c >> 2) & 1
                wc = (fx if di else 1 - fx) * (fy if dj else 1 - fy) * (fz if dm else 1 - fz)
                cr += wc * grid[i + di, j + dj, m + dm, 1]
                cg += wc * grid[i + di, j + dj, m + dm, 2]
                cb += wc * grid[i + di, j + dj, m + dm, 3]
            acc_r += w * _lookup(colour, cr)
            acc_g += w * _lookup(colour, cg)
            acc_b += w * _lookup(colour, cb)
            acc_d += w * t
            T -= w
            if T < T_MIN:
                break
        br, bg_, bb = background(dz, zenith, horizon, ground)
        out_rgb[n, q, 0] = min(255, int((acc_r + T * br) * 255 + 0.5))
        out_rgb[n, q, 1] = min(255, int((acc_g + T * bg_) * 255 + 0.5))
        out_rgb[n, q, 2] = min(255, int((acc_b + T * bb) * 255 + 0.5))
        out_depth[n, q] = acc_d / (1.0 - T) / norm if T < 0.5 else np.inf


class VolumetricRenderer:
    """Renders a :class:`VolumetricField`; the same ``render`` interface as the reference renderer."""

    def __init__(self, field: VolumetricField) -> None:
        self.field = field
        self._tables = _tables(field.density_range, field.step)
        self._column = column_distance(field.empty, field.box)
        self._dirs: dict[Camera, np.ndarray] = {}

    def render(self, c2w: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """c2w (N, 4, 4) -> rgb (N, H, W, 3) uint8, depth (N, H, W) float32 [m], inf where sky."""
        c2w = np.ascontiguousarray(c2w, dtype=np.float64).reshape(-1, 4, 4)
        dirs = self._dirs.get(camera)
        if dirs is None:
            dirs = self._dirs[camera] = np.ascontiguousarray(camera.directions().reshape(-1, 3))
        n, p = len(c2w), len(dirs)
        rgb = np.empty((n, p, 3), np.uint8)
        depth = np.empty((n, p), np.float32)
        b = self.field
        _render(c2w, dirs, b.grid, b.empty, self._column, b.dense, b.box[0], b.box[1], b.step, b.max_span,
                *self._tables, *b.background, rgb, depth)
        return rgb.reshape(n, camera.height, camera.width, 3), depth.reshape(n, camera.height, camera.width)
