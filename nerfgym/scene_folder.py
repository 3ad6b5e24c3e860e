"""A scene folder's contract: the files ``nerfgym bake`` writes (:mod:`nerfgym.bake`) and the env reads
(:mod:`nerfgym.envs.scene`), and the formats of the field's two bakes.

**Files.** ``surface.npz`` (:class:`SurfaceField`, the env's ``renderer="surface"``), ``volumetric.npz``
(:class:`VolumetricField`, ``renderer="volumetric"``; folders baked before the rename hold it as
``baked.npz``, which still loads), ``road_network.json`` (the road graph, :mod:`nerfgym.town.roads`) and, for
towns from the reference generator, ``scene.json`` (houses, trees and poles, :class:`nerfgym.town.layout.Town`).
A capture's dataset folder holds the same two JSON files by the same names.

**Volumetric format** (``nerfgym.baked_field``, version 1; the id predates the file's rename and names the same
format). A JSON header (format, version, the producing config, box, density code range, sample step,
background) and the arrays ``grid`` (4, nz, nx, ny) uint8 (planes compress better; (nx, ny, nz, 4) in memory),
``empty`` and ``dense`` (nx-1, ny-1, nz-1) uint8. Density codes 0..255 span ``density_range`` of raw density
(the convention of :mod:`nerfgym.grid`) linearly; colour codes span [-COLOUR_RANGE, COLOUR_RANGE] of raw colour.

**Surface format** (``nerfgym.surface_field``, version 2): see :class:`SurfaceField`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nerfgym.errors import ArtifactError
from nerfgym.io import read_npz_artifact, write_npz_artifact

SURFACE_FILE = "surface.npz"
VOLUMETRIC_FILE = "volumetric.npz"
LEGACY_VOLUMETRIC_FILE = "baked.npz"  # VOLUMETRIC_FILE's name in scene folders baked before the rename
ROADS_FILE = "road_network.json"
SCENE_FILE = "scene.json"
BAKE_FILES = {"surface": SURFACE_FILE, "volumetric": VOLUMETRIC_FILE}  # each bake's name (its renderer's) -> file

COLOUR_RANGE = 7.0  # raw colours are clipped to [-7, 7] (sigmoid 0.001 .. 0.999) before quantising
VOLUMETRIC_FORMAT = "nerfgym.baked_field"
VOLUMETRIC_VERSION = 1
SURFACE_FORMAT = "nerfgym.surface_field"
SURFACE_VERSION = 2  # 2: the leap distances are stored


def bake_path(folder: str | os.PathLike, bake: str) -> Path:
    """The file of ``bake`` ("surface" or "volumetric") in scene folder ``folder``: for "volumetric", the legacy
    ``baked.npz`` when only that one is there."""
    folder = Path(folder)
    path = folder / BAKE_FILES[bake]
    legacy = folder / LEGACY_VOLUMETRIC_FILE
    return legacy if bake == "volumetric" and not path.exists() and legacy.exists() else path


@dataclass
class VolumetricField:
    """The volumetric bake: the field's raw grid, quantised, and what is needed to render it (the module
    docstring has the format; :mod:`nerfgym.render.volumetric` renders it)."""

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
        header = {"format": VOLUMETRIC_FORMAT, "format_version": VOLUMETRIC_VERSION, "config": self.config,
                  "box": self.box.tolist(), "density_range": list(self.density_range), "step": self.step,
                  "background": [c.tolist() for c in self.background]}
        planes = np.ascontiguousarray(self.grid.transpose(3, 2, 0, 1))  # one plane per channel and height: compresses
        write_npz_artifact(path, header, {"grid": planes, "empty": self.empty, "dense": self.dense}, compress=True)

    @classmethod
    def load(cls, path: str | os.PathLike) -> VolumetricField:
        path = Path(path)
        header, data = _read_bake(path, VOLUMETRIC_FORMAT, VOLUMETRIC_VERSION, "volumetric field",
                                  ("grid", "empty", "dense"))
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


@dataclass
class SurfaceField:
    """The surface bake: which cells are solid, and the colour each shows (:mod:`nerfgym.render.surface`).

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
        header, data = _read_bake(path, SURFACE_FORMAT, SURFACE_VERSION, "surface field",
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


def _read_bake(path: Path, fmt: str, version: int, what: str, names: tuple[str, ...]) -> tuple[dict, dict]:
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
