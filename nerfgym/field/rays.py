"""Rays for training: image pixels under (refined) poses, and the road prior's rays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.road import RoadNetwork

from nerfgym.cameras import Camera, project, rotation_from_axis_angle
from nerfgym.town.drivable import DrivableSurface
from nerfgym.town.roads import sample_lane_points


def corrected_poses(c2w: np.ndarray, corrections: np.ndarray) -> np.ndarray:
    """Apply per-image corrections (N, 6) = (rotation vector [rad], translation [m]) to c2w (N, 4, 4).

    The rotation turns the camera about its own centre, in the world frame.
    """
    out = np.array(c2w, dtype=np.float64, copy=True)
    for pose, xi in zip(out, corrections, strict=True):
        pose[:3, :3] = rotation_from_axis_angle(xi[:3]) @ pose[:3, :3]
        pose[:3, 3] += xi[3:]
    return out


def world_rays(c2w: np.ndarray, image_idx: np.ndarray, dirs_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origins and unit directions (M, 3) of pixels with camera-frame directions (M, 3) in images (M,)."""
    rot = c2w[image_idx, :3, :3]
    return c2w[image_idx, :3, 3].copy(), np.einsum("mij,mj->mi", rot, dirs_cam)


def sample_road_points(road: RoadNetwork, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) points spread uniformly over the road surface (the union of all lanes) [m]."""
    return sample_lane_points(road, n, rng, lateral_share=1.0)[0]


def road_prior_rays(points: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays normal to the road: origins ``height`` above each point (M, 2), looking straight down.

    Returns origins (M, 3), unit directions (M, 3) and the target ray distance (M,) [m].
    """
    origins = np.column_stack([points, np.full(len(points), height)])
    dirs = np.tile([0.0, 0.0, -1.0], (len(points), 1))
    return origins, dirs, np.full(len(points), height)


def street_prior_rays(points: np.ndarray, heading: np.ndarray, height: float, rng: np.random.Generator,
                      drivable: DrivableSurface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays that graze the road as a car's camera sees it: from ``height`` above a point of the same lane, 2 to 8
    heights back along its heading, to each road point (M, 2). A ray whose ground track leaves the road
    (``drivable``'s surface; in a turn, say) is vertical instead (:func:`road_prior_rays`).

    Any density above the road lies in front of the road point on such a ray and shortens its depth, which a
    vertical ray does not see: a prior of vertical rays alone can build the road as a slab above it.
    Returns origins (M, 3), unit directions (M, 3) and the target ray distance (M,) [m]."""
    back = rng.uniform(2.0, 8.0, len(points)) * height
    step = np.stack([np.cos(heading), np.sin(heading)], -1)
    start = points - back[:, None] * step
    track = start[:, None] + np.linspace(0.0, 1.0, 6)[None, :, None] * (points - start)[:, None]
    keep = drivable.contains(track).all(1, keepdims=True)  # (M, 1): the whole track on the road
    origins = np.column_stack([np.where(keep, start, points), np.full(len(points), height)])
    vec = np.column_stack([points, np.zeros(len(points))]) - origins
    depth = np.linalg.norm(vec, axis=1)
    return origins, vec / depth[:, None], depth


def median_colour(points: np.ndarray, images: np.ndarray, c2w: np.ndarray, camera: Camera) -> np.ndarray | None:
    """Median colour (3,) in [0, 1] of the pixels of ``images`` (N, H, W, 3) uint8 onto which world ``points``
    (M, 3) project, over all views; None if no point falls in any view.

    Occlusion is ignored; the median over many views and points is robust to the few pixels that show
    something in front of the points.
    """
    samples = []
    for img, pose in zip(images, c2w, strict=True):
        px, depth = project(points, pose, camera)
        u, v = np.floor(px[:, 0]).astype(int), np.floor(px[:, 1]).astype(int)
        ok = (depth > 0) & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
        samples.append(img[v[ok], u[ok]])
    pixels = np.concatenate(samples)
    return np.median(pixels, axis=0) / 255.0 if len(pixels) else None


def estimate_road_colour(road: RoadNetwork, images: np.ndarray, c2w: np.ndarray, camera: Camera,
                         rng: np.random.Generator, n_points: int = 2000) -> np.ndarray | None:
    """:func:`median_colour` (3,) of random points on the roads."""
    return median_colour(np.column_stack([sample_road_points(road, n_points, rng), np.zeros(n_points)]), images, c2w,
                         camera)


def estimate_border_colour(box: np.ndarray, band: float, images: np.ndarray, c2w: np.ndarray, camera: Camera,
                           rng: np.random.Generator, n_points: int = 2000) -> np.ndarray | None:
    """:func:`median_colour` (3,) of random ground points (z = 0) within ``band`` (a fraction of the box's
    horizontal extent) of the sides of ``box`` (2, 3) [m]: what the world looks like where the box ends."""
    lo, hi = box[0, :2], box[1, :2]
    width = band * (hi - lo).max()
    xy = rng.uniform(lo, hi, (20 * n_points, 2))
    xy = xy[(np.minimum(xy - lo, hi - xy) < width).any(1)][:n_points]
    return median_colour(np.column_stack([xy, np.zeros(len(xy))]), images, c2w, camera)


@dataclass
class PoseAdam:
    """Adam for the small pose-correction array."""

    x: np.ndarray
    m: np.ndarray
    v: np.ndarray
    t: int = 0

    def step(self, g: np.ndarray, lr: float | np.ndarray, betas: tuple[float, float]) -> None:
        self.t += 1
        self.m = betas[0] * self.m + (1 - betas[0]) * g
        self.v = betas[1] * self.v + (1 - betas[1]) * g * g
        self.x -= lr * (self.m / (1 - betas[0] ** self.t)) / (np.sqrt(self.v / (1 - betas[1] ** self.t)) + 1e-12)
