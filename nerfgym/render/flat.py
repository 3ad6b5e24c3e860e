"""The trivial renderer that serves tests: a flat ground (road grey, grass green) under a sky gradient.

Same ``render`` interface as :class:`~nerfgym.render.reference.ReferenceRenderer` and
:class:`~nerfgym.render.volumetric.VolumetricRenderer`, from nothing but the road graph.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.road import RoadNetwork

from nerfgym.cameras import Camera, camera_rays
from nerfgym.grid import backgrounds
from nerfgym.town.roads import drivable_raster

ROAD, GRASS = np.array([80, 80, 84], np.uint8), np.array([77, 128, 54], np.uint8)
ZENITH, HORIZON = np.array([92.0, 143.0, 219.0]) / 255, np.array([204.0, 219.0, 237.0]) / 255
RESOLUTION = 0.01  # [m] of the road raster


class FlatRenderer:
    """Renders the road network's drivable surface on the plane z = 0 within ``bounds``."""

    def __init__(self, net: RoadNetwork, bounds: tuple[float, float, float, float]) -> None:
        self.bounds = bounds
        self.road = drivable_raster(net, bounds, RESOLUTION)

    def render(self, c2w: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """c2w (N, 4, 4) -> rgb (N, H, W, 3) uint8, depth (N, H, W) float32 [m], inf where sky."""
        c2w = np.asarray(c2w, dtype=np.float64).reshape(-1, 4, 4)
        o, d = camera_rays(c2w, camera)
        down = d[..., 2] < -1e-9
        t = np.where(down, -o[..., 2] / np.where(down, d[..., 2], -1.0), np.inf)  # depth: dirs have unit z in camera
        xy = o[..., :2] + np.where(down, t, 0.0)[..., None] * d[..., :2]
        h, w = self.road.shape
        c = np.clip(((xy[..., 0] - self.bounds[0]) / RESOLUTION).astype(np.int64), 0, w - 1)
        r = np.clip(((xy[..., 1] - self.bounds[1]) / RESOLUTION).astype(np.int64), 0, h - 1)
        ground = np.where(self.road[r, c][..., None], ROAD, GRASS)
        unit = (d / np.linalg.norm(d, axis=-1, keepdims=True)).reshape(-1, 3)
        sky = np.rint(backgrounds(unit, ZENITH, HORIZON, GRASS / 255) * 255).astype(np.uint8).reshape(d.shape)
        return np.where(down[..., None], ground, sky), t.astype(np.float32)
