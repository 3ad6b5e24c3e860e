"""The bake's options: :class:`SurfaceBakeConfig`, how :func:`nerfgym.bake.bake_surface` turns a fitted field into
opaque surfaces (``nerfgym bake`` takes each field as a flag). Saved in the surface bake's header."""

from __future__ import annotations

from dataclasses import dataclass

from nerfgym.errors import ConfigError


@dataclass(frozen=True)
class SurfaceBakeConfig:
    """How :func:`nerfgym.bake.bake_surface` turns a fitted field into opaque surfaces. Lengths in metres."""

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
