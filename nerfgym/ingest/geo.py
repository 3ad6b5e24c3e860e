"""nerfgym's world frame on the Earth: x east, y north, z up [m] around a chosen origin.

The one place where latitude, longitude and altitude become world metres (``nerfgym roads`` and ``nerfgym poses``
share it, so that a town's roads and its cameras land in the same frame). pyproj does the projection: a
transverse Mercator centred on the origin, whose scale error is below 1e-6 within 6 km of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from nerfgym.errors import ConfigError


@dataclass(frozen=True)
class LocalFrame:
    """The world frame's origin: latitude and longitude [deg], and the altitude [m] that is z = 0."""

    lat: float
    lon: float
    alt: float = 0.0

    def __post_init__(self) -> None:
        if not (-90 < self.lat < 90 and -180 <= self.lon <= 180):
            raise ConfigError(f"origin: latitude in (-90, 90) and longitude in [-180, 180] expected, got "
                              f"{self.lat}, {self.lon}")

    @classmethod
    def parse(cls, text: str) -> LocalFrame:
        """From ``"LAT,LON"`` or ``"LAT,LON,ALT"`` (a command line's ``--origin``)."""
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            values = []
        if len(values) not in (2, 3):
            raise ConfigError(f"--origin: expected LAT,LON or LAT,LON,ALT in degrees (and metres), got {text!r}")
        return cls(*values)

    def _transformer(self, inverse: bool = False):
        return _transformer(self.lat, self.lon, inverse)

    def to_local(self, lat, lon, alt=None) -> np.ndarray:
        """World coordinates (N, 2) of latitudes and longitudes (N,) [deg], or (N, 3) with altitudes (N,) [m]."""
        x, y = self._transformer().transform(np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64))
        xy = np.stack([np.atleast_1d(x), np.atleast_1d(y)], -1)
        if alt is None:
            return xy
        return np.column_stack([xy, np.atleast_1d(np.asarray(alt, dtype=np.float64)) - self.alt])

    def to_geodetic(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latitudes and longitudes (N,) [deg] of world points (N, 2) [m]: the inverse of :meth:`to_local`."""
        xy = np.asarray(xy, dtype=np.float64)
        lon, lat = self._transformer(inverse=True).transform(xy[:, 0], xy[:, 1])
        return np.asarray(lat), np.asarray(lon)

    def to_dict(self) -> dict:
        return {"lat": self.lat, "lon": self.lon, "alt": self.alt}


def check_origin(origin: LocalFrame, lo: np.ndarray, hi: np.ndarray, owner: str, what: str = "the map") -> None:
    """A ConfigError naming ``owner`` unless ``origin`` lies on ``what`` (a map, GPS positions) whose (lat, lon) box
    is lo..hi, or within half its size (and 0.01 deg) of it; it says so if LON,LAT would lie on it."""
    margin = np.maximum((hi - lo) / 2, 0.01)
    inside = bool((np.array([origin.lat, origin.lon]) >= lo - margin).all() and
                  (np.array([origin.lat, origin.lon]) <= hi + margin).all())
    if inside:
        return
    swapped = bool((np.array([origin.lon, origin.lat]) >= lo - margin).all() and
                   (np.array([origin.lon, origin.lat]) <= hi + margin).all())
    raise ConfigError(f"{owner}={origin.lat:g},{origin.lon:g} is off {what} (latitudes {lo[0]:.5f} to {hi[0]:.5f}, "
                      f"longitudes {lo[1]:.5f} to {hi[1]:.5f})" + ("; it looks like LON,LAT: give LAT,LON"
                                                                   if swapped else "; expected LAT,LON on it"))


@lru_cache(maxsize=8)
def _transformer(lat: float, lon: float, inverse: bool):
    """The projection to (or from) the frame at ``lat``, ``lon``: built once per origin (building takes ms)."""
    from pyproj import Transformer

    local = f"+proj=tmerc +lat_0={lat} +lon_0={lon} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
    src, dst = ("EPSG:4326", local) if not inverse else (local, "EPSG:4326")
    return Transformer.from_crs(src, dst, always_xy=True)
