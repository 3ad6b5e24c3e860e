"""The grid a fit bakes and the env renders: the contract between :mod:`nerfgym.field` and :mod:`nerfgym.render`.

**Values.** Raw values at the vertices of a grid spanning the scene box, (nx, ny, nz, 4): density, then
RGB. A sample interpolates the raw values trilinearly, then activates them ("post-activation", as DVGO
does, gives sharp surfaces)::

    sigma = softplus(raw_density + DENSITY_SHIFT) * DENSITY_SCALE   [1/m]
    rgb = sigmoid(raw_rgb)                                           in [0, 1]

**Rays.** A ray ``o + t d`` (unit ``d``, ``t`` [m]) sees the grid between its entry and exit of the box
(:func:`box_interval`); what is left of its transmittance sees the :func:`background`: a sky gradient
above the horizon, a constant ground colour below it.

**File.** ``baked.npz`` (:class:`BakedField`): a JSON header (format, version, the producing config,
box, density code range, sample step, background) and the arrays ``grid`` (4, nz, nx, ny) uint8 (planes
compress better; (nx, ny, nz, 4) in memory), ``empty`` and ``dense`` (nx-1, ny-1, nz-1) uint8. Density
codes 0..255 span ``density_range`` of raw density linearly; colour codes span [-COLOUR_RANGE,
COLOUR_RANGE] of raw colour.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit, prange

from nerfgym.errors import ArtifactError
from nerfgym.io import read_npz_artifact, write_npz_artifact

DENSITY_SHIFT = -3.0
DENSITY_SCALE = 25.0
SOLID = 5.0  # [1/m]: density of a surface (what the bake calls dense and the fit's air clearing stops at)
COLOUR_RANGE = 7.0  # raw colours are clipped to [-7, 7] (sigmoid 0.001 .. 0.999) before quantising
BAKED_FORMAT = "nerfgym.baked_field"
BAKED_VERSION = 1


def density(raw: np.ndarray) -> np.ndarray:
    """Density sigma [1/m] of raw density values (any shape), float64."""
    return np.logaddexp(0.0, np.asarray(raw) + DENSITY_SHIFT) * DENSITY_SCALE


def raw_density(sigma: float | np.ndarray) -> np.ndarray:
    """The raw density value(s) whose density is ``sigma`` [1/m] > 0 (any shape), float64: the inverse of
    :func:`density`, as ``s + log(-expm1(-s))`` with s = sigma / DENSITY_SCALE, which neither overflows
    for dense sigma nor loses digits for thin ones."""
    s = np.asarray(sigma, np.float64) / DENSITY_SCALE
    return s + np.log(-np.expm1(-s)) - DENSITY_SHIFT


def grid_shape(box: np.ndarray, resolution: int) -> tuple[int, int, int]:
    """Vertices per axis of a grid over ``box`` (2, 3) [m] with ``resolution`` vertices along its longest side."""
    extent = np.asarray(box[1], np.float64) - np.asarray(box[0], np.float64)
    n = np.maximum(2, np.round(extent / extent.max() * (resolution - 1)).astype(int) + 1)
    return int(n[0]), int(n[1]), int(n[2])


# The kernels of nerfgym.field.voxel_kernels and nerfgym.render.baked inline these and freeze the constants
# above into numba's on-disk cache, which only watches their own files: after editing this module, delete
# the *.nbi / *.nbc files in nerfgym/field/__pycache__ and nerfgym/render/__pycache__.
@njit(inline="always")
def _slab(o, d, lo, hi, t0, t1):
    """Clip [t0, t1] to the slab lo <= o + t d <= hi of one axis (scalars)."""
    if abs(d) < 1e-12:
        return (t0, t1) if lo <= o <= hi else (1.0, 0.0)
    ta, tb = (lo - o) / d, (hi - o) / d
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@njit(inline="always")
def box_interval(ox, oy, oz, dx, dy, dz, lo, hi):
    """(t0, t1) [m]: the part t >= 0 of the ray o + t d (scalars) inside the box ``lo``, ``hi`` (3,) [m];
    empty (no samples) unless t1 > t0."""
    t0, t1 = _slab(ox, dx, lo[0], hi[0], 0.0, 1e30)
    t0, t1 = _slab(oy, dy, lo[1], hi[1], t0, t1)
    return _slab(oz, dz, lo[2], hi[2], t0, t1)


@njit(inline="always")
def background(dz, zenith, horizon, ground):
    """(r, g, b) in [0, 1] seen past the grid along a unit direction whose z component is ``dz``: from
    ``horizon`` to ``zenith`` (3,) by sqrt(dz) above the horizon, ``ground`` (3,) below it."""
    if dz > 0:
        e = math.sqrt(dz)
        return (horizon[0] + (zenith[0] - horizon[0]) * e, horizon[1] + (zenith[1] - horizon[1]) * e,
                horizon[2] + (zenith[2] - horizon[2]) * e)
    return ground[0], ground[1], ground[2]


@njit(inline="always")
def camera_ray(c2w, dirs_cam, n, q):
    """Camera n's ray through pixel q: origin (ox, oy, oz), unit direction (dx, dy, dz) and the length ``norm`` of
    the pixel's camera-frame direction (z = -1), so that camera depth = t / norm. c2w (N, 4, 4), dirs_cam (P, 3)."""
    a0, a1, a2 = dirs_cam[q, 0], dirs_cam[q, 1], dirs_cam[q, 2]
    dx = c2w[n, 0, 0] * a0 + c2w[n, 0, 1] * a1 + c2w[n, 0, 2] * a2
    dy = c2w[n, 1, 0] * a0 + c2w[n, 1, 1] * a1 + c2w[n, 1, 2] * a2
    dz = c2w[n, 2, 0] * a0 + c2w[n, 2, 1] * a1 + c2w[n, 2, 2] * a2
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    return c2w[n, 0, 3], c2w[n, 1, 3], c2w[n, 2, 3], dx / norm, dy / norm, dz / norm, norm


@njit(parallel=True, cache=True)
def box_and_background(origins, dirs, lo, hi, zenith, horizon, ground):
    """:func:`box_interval` and :func:`background` of a batch: origins, dirs (R, 3) float64, unit dirs.

    Returns near, far (R,) [m] (far = near where the ray misses the box) and the background (R, 3).
    """
    n = origins.shape[0]
    near, far, colour = np.empty(n), np.empty(n), np.empty((n, 3))
    for r in prange(n):
        o, d = origins[r], dirs[r]
        t0, t1 = box_interval(o[0], o[1], o[2], d[0], d[1], d[2], lo, hi)
        near[r], far[r] = t0, max(t0, t1)
        colour[r, 0], colour[r, 1], colour[r, 2] = background(d[2], zenith, horizon, ground)
    return near, far, colour


@njit(parallel=True, cache=True)
def backgrounds(dirs, zenith, horizon, ground):
    """:func:`background` of a batch of unit directions (R, 3) float64: colours (R, 3) in [0, 1]."""
    out = np.empty((dirs.shape[0], 3))
    for r in prange(dirs.shape[0]):
        out[r, 0], out[r, 1], out[r, 2] = background(dirs[r, 2], zenith, horizon, ground)
    return out


@dataclass
class BakedField:
    """A baked grid and what is needed to render it (the module docstring has the format)."""

    grid: np.ndarray  # (nx, ny, nz, 4) uint8: density code, then RGB codes
    empty: np.ndarray  # (nx-1, ny-1, nz-1) uint8: each cell's distance to the nearest seen cell [cells]
    dense: np.ndarray  # (nx-1, ny-1, nz-1) uint8: each cell's distance to the nearest dense cell [cells]
    box: np.ndarray  # (2, 3) float64 [m]
    density_range: tuple[float, float]  # raw density at code 0 and code 255
    step: float  # [m] between samples along a ray
    background: tuple[np.ndarray, np.ndarray, np.ndarray]  # sky zenith, sky horizon, ground colours (3,) in [0, 1]
    config: dict  # what produced it: the field's config, the bake options, the town

    @property
    def max_span(self) -> int:
        return int(self.config["bake"]["max_span"])

    @property
    def nbytes(self) -> int:
        return int(self.grid.nbytes + self.empty.nbytes + self.dense.nbytes)

    def save(self, path: str | os.PathLike) -> None:
        header = {"format": BAKED_FORMAT, "format_version": BAKED_VERSION, "config": self.config,
                  "box": self.box.tolist(), "density_range": list(self.density_range), "step": self.step,
                  "background": [c.tolist() for c in self.background]}
        planes = np.ascontiguousarray(self.grid.transpose(3, 2, 0, 1))  # one plane per channel and height: compresses
        write_npz_artifact(path, header, {"grid": planes, "empty": self.empty, "dense": self.dense}, compress=True)

    @classmethod
    def load(cls, path: str | os.PathLike) -> BakedField:
        path = Path(path)
        header, data = _read_scene_file(path, BAKED_FORMAT, BAKED_VERSION, "baked field", ("grid", "empty", "dense"))
        planes, empty, dense = data["grid"], data["empty"], data["dense"]
        if planes.ndim != 4 or planes.shape[0] != 4:
            raise ArtifactError(f"{path}: array 'grid' has shape {planes.shape}, expected (4, nz, nx, ny)")
        grid = planes.transpose(2, 3, 1, 0)
        cells = tuple(n - 1 for n in grid.shape[:3])
        if (grid.dtype != np.uint8 or grid.ndim != 4 or grid.shape[3] != 4 or empty.shape != cells
                or dense.shape != cells):
            raise ArtifactError(f"{path}: arrays 'grid' {grid.shape} {grid.dtype}, 'empty' {empty.shape} and 'dense' "
                                f"{dense.shape} do not fit together (expected (nx, ny, nz, 4) uint8 and cells {cells})")
        bg = tuple(np.asarray(c, np.float64) for c in header["background"])
        return cls(np.ascontiguousarray(grid), np.ascontiguousarray(empty, np.uint8),
                   np.ascontiguousarray(dense, np.uint8), np.asarray(header["box"], np.float64),
                   tuple(header["density_range"]), float(header["step"]), bg, header["config"])  # type: ignore[arg-type]


SURFACE_FORMAT = "nerfgym.surface_field"
SURFACE_VERSION = 2  # 2: the leap distances are stored


@dataclass
class SurfaceField:
    """An opaque surface bake: which cells are solid, and the colour each shows (:mod:`nerfgym.render.surface`).

    **Cells.** The cells of a grid of (nx, ny, nz) vertices spanning ``box``: (nx-1, ny-1, nz-1), each solid or
    empty, above the ground plane z = 0. A ray stops at the first solid cell it enters and takes that cell's
    colour for the axis of the face it entered through (x, y or z: a roof's edge shows the roof from above and
    the wall from the side), or else at the ground plane, whose colour is one per column (i, j).

    **File.** ``surface.npz``: a JSON header (format, version, the producing config, box, background) and the
    arrays ``solid`` (the cells' occupancy, ``np.packbits`` of the C-order flat array), ``colours``
    (S, 3, 3) uint8, for each surface cell (a solid cell with an empty or outside 6-neighbour) in C order,
    its colour per entry axis, ``ground`` (nx-1, ny-1, 3) uint8, and ``leaps`` (:func:`leap_distances` of
    ``solid``, stored because computing it takes longer than loading everything else).
    """

    solid: np.ndarray  # (nx-1, ny-1, nz-1) bool
    colours: np.ndarray  # (S, 3, 3) uint8: surface cells in C order, entry axis x / y / z, RGB
    ground: np.ndarray  # (nx-1, ny-1, 3) uint8: the ground plane's colour per column
    box: np.ndarray  # (2, 3) float64 [m]
    background: tuple[np.ndarray, np.ndarray, np.ndarray]  # sky zenith, sky horizon, ground colours (3,) in [0, 1]
    config: dict  # what produced it: the field's config, the bake options, the town
    leaps: np.ndarray = None  # type: ignore[assignment]  # (nx-1, ny-1, nz-1) uint8, leap_distances(solid) if None

    def __post_init__(self) -> None:
        if self.leaps is None:
            self.leaps = leap_distances(self.solid)

    @property
    def surface(self) -> np.ndarray:
        """(nx-1, ny-1, nz-1) bool: solid cells with a 6-neighbour that is empty or outside the grid."""
        return surface_cells(self.solid)

    @property
    def nbytes(self) -> int:
        return int(self.solid.size // 8 + self.colours.nbytes + self.ground.nbytes + self.leaps.nbytes)

    def save(self, path: str | os.PathLike) -> None:
        header = {"format": SURFACE_FORMAT, "format_version": SURFACE_VERSION, "config": self.config,
                  "box": self.box.tolist(), "shape": list(self.solid.shape),
                  "background": [c.tolist() for c in self.background]}
        write_npz_artifact(path, header, {"solid": np.packbits(self.solid.ravel()), "colours": self.colours,
                                          "ground": self.ground, "leaps": self.leaps}, compress=True)

    @classmethod
    def load(cls, path: str | os.PathLike) -> SurfaceField:
        path = Path(path)
        header, data = _read_scene_file(path, SURFACE_FORMAT, SURFACE_VERSION, "surface field",
                                        ("solid", "colours", "ground", "leaps"))
        shape = tuple(int(n) for n in header["shape"])
        bits, colours = data["solid"], data["colours"]
        if len(shape) != 3 or bits.dtype != np.uint8 or bits.size != -(-math.prod(shape) // 8):
            raise ArtifactError(f"{path}: array 'solid' holds {bits.size} bytes, expected {-(-math.prod(shape) // 8)} "
                                f"for cells {shape}")
        solid = np.unpackbits(bits, count=math.prod(shape)).astype(bool).reshape(shape)
        n_surface = int(surface_cells(solid).sum())
        if colours.dtype != np.uint8 or colours.shape != (n_surface, 3, 3):
            raise ArtifactError(f"{path}: array 'colours' has shape {colours.shape} {colours.dtype}, expected "
                                f"({n_surface}, 3, 3) uint8 (one per surface cell)")
        ground = data["ground"]
        if ground.dtype != np.uint8 or ground.shape != (*shape[:2], 3):
            raise ArtifactError(f"{path}: array 'ground' has shape {ground.shape} {ground.dtype}, expected "
                                f"({shape[0]}, {shape[1]}, 3) uint8 (one colour per column)")
        leaps = data["leaps"]
        if leaps.dtype != np.uint8 or leaps.shape != shape or not np.array_equal(leaps == 0, solid):
            raise ArtifactError(f"{path}: array 'leaps' ({leaps.shape} {leaps.dtype}) is not the solid cells' leap "
                                f"distances (expected {shape} uint8, 0 exactly where a cell is solid)")
        bg = tuple(np.asarray(c, np.float64) for c in header["background"])
        return cls(solid, np.ascontiguousarray(colours), np.ascontiguousarray(ground),
                   np.asarray(header["box"], np.float64), bg, header["config"],  # type: ignore[arg-type]
                   np.ascontiguousarray(leaps))


def _read_scene_file(path: Path, fmt: str, version: int, what: str, names: tuple[str, ...]) -> tuple[dict, dict]:
    """A bake's header and arrays, checked for format, version and the arrays ``names``."""
    header, data = read_npz_artifact(path, fmt, version, what, hint="make one with `nerfgym bake RUN --out DIR`")
    missing = set(names) - set(data)
    if missing:
        raise ArtifactError(f"{path}: array(s) {sorted(missing)} missing from the {what}")
    return header, data


def leap_distances(solid: np.ndarray) -> np.ndarray:
    """(nx, ny, nz) uint8: each cell's chessboard distance [cells] to the nearest solid cell of ``solid`` (0:
    solid), capped at 255: the cube of cells closer than that is empty (:mod:`nerfgym.render.surface` leaps it)."""
    from scipy import ndimage

    if not solid.any():
        return np.full(solid.shape, 255, np.uint8)
    return np.minimum(ndimage.distance_transform_cdt(~solid, metric="chessboard"), 255).astype(np.uint8)


def surface_cells(solid: np.ndarray) -> np.ndarray:
    """(nx, ny, nz) bool: the solid cells of ``solid`` (same shape) with a 6-neighbour empty or outside it."""
    padded = np.pad(solid, 1, constant_values=False)
    inner = np.ones_like(solid)
    for a in range(3):
        for s in (-1, 1):
            inner &= np.roll(padded, s, axis=a)[1:-1, 1:-1, 1:-1]
    return solid & ~inner
