"""Monte-Carlo localization on the aerial field: a particle filter whose map is the field's surface bake.

Particles over (x, y, yaw) start anywhere on the drivable area (no known start), move with the IMU's yaw
rate and the wheel speed, and are weighted by how well a small render of the field at each particle matches
the car camera's image. The match is the normalised cross-correlation of gradient images, which survives
the field-to-town gap better than raw colours (``benchmarks/bench_mcl.py`` measures it). Resampling injects
a few random particles (a kidnapped car recovers), the particle count shrinks once the cloud has converged,
and a final refinement searches a small grid of poses around the estimate. Only the field is used: never a
reference view.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from nerfgym.agents.poses import drivable_poses, mean_pose
from nerfgym.envs.car import slip_from_yaw_rate
from nerfgym.errors import ConfigError
from nerfgym.scale import at_scale, follows_scale
from nerfgym.town.routes import wrap_angle


@dataclass(frozen=True)
class MCLConfig:
    """The particle filter's settings. Lengths in metres, angles in radians."""

    particles: int = 3000
    """Particles while lost (at the start, and whenever the cloud spreads out)."""
    tracking_particles: int = 300
    """Particles once the cloud has converged."""
    size: int = 16
    """Width and height [px] of the descriptor images."""
    supersample: int = 1
    """The particles' views are rendered at ``supersample`` times ``size`` and area-averaged to it (1: at ``size``).
    Measured (``benchmarks/bench_mcl.py --set supersample=2``, benchmarks/RESULTS.md 2026-12-25 (session 20)): 2
    takes 3-6x the time for the same accuracy (0.029-0.045 m against 0.034-0.042 m with 1, on four fields)."""
    motion_xy: float = follows_scale(0.01)
    """Standard deviation of the position noise added per step [m; 0.01 at scale 1, the scene's scale times it when
    None], on top of 10% of the distance driven."""
    motion_yaw: float = 0.01
    """Standard deviation of the yaw noise added per step [rad]."""
    temperature: float = 0.04
    """Softness of the weights: w = exp((score - best) / temperature), score the correlation in [-1, 1]."""
    inject: float = 0.02
    """Share of particles redrawn anywhere on the drivable area at every resampling."""
    relocalize: float = 0.5
    """Share of the ``particles`` redrawn anywhere on the drivable area when a cloud that had converged has stayed
    spread out for ``patience`` frames: resampling a lost cloud alone keeps it where the car no longer is."""
    patience: int = 10
    """Frames a converged cloud may stay unconverged (a turn, a poor view) before it counts as lost."""
    converged: float = follows_scale(0.15)
    """Spread [m; 0.15 at scale 1] (RMS distance of particles from their mean) under which the cloud counts as
    converged."""
    refine: bool = True
    """Search a 3 x 3 x 3 grid (one refine_xy and refine_yaw step either way) around the estimate."""
    refine_xy: float = follows_scale(0.02)
    """Step [m; 0.02 at scale 1] of that grid in x and y."""
    refine_yaw: float = 0.02
    """Step [rad] of that grid in yaw."""
    locked: float = follows_scale(0.3)
    """Position error [m; 0.3 at scale 1] under which a drive's estimates count as locked on (:func:`converged_from`:
    the RMSE the tables report is over the frames from there)."""
    metric: str = "gradient"
    """"gradient" (NCC of x and y gradients of grey images) or "colour" (NCC of the colour images)."""
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.particles, self.tracking_particles, self.size, self.supersample) < 1 or self.temperature <= 0:
            raise ConfigError(f"MCLConfig: particles, tracking_particles, size and supersample >= 1, temperature > 0 "
                              f"expected, got {self}")
        if self.metric not in ("gradient", "colour") or not 0 <= self.inject < 1 or not 0 <= self.relocalize <= 1:
            raise ConfigError(f"MCLConfig: metric 'gradient' or 'colour', inject in [0, 1) and relocalize in [0, 1] "
                              f"expected, got {self}")


def descriptors(images: np.ndarray, size: int, metric: str = "gradient") -> np.ndarray:
    """(N, D) float32 zero-mean unit-norm descriptors of images (N, H, W, 3) uint8, area-averaged to size x size."""
    small = (images if images.shape[1:3] == (size, size) else
             np.stack([cv2.resize(im, (size, size), interpolation=cv2.INTER_AREA) for im in images]))
    small = small.astype(np.float32) / 255.0
    if metric == "gradient":
        grey = small @ np.array([0.299, 0.587, 0.114], np.float32)
        feats = np.concatenate([np.diff(grey, axis=1).reshape(len(images), -1),
                                np.diff(grey, axis=2).reshape(len(images), -1)], 1)
    else:
        feats = small.reshape(len(images), -1)
    feats = feats - feats.mean(1, keepdims=True)
    return feats / (np.linalg.norm(feats, axis=1, keepdims=True) + 1e-6)


class MapLocalizer:
    """A particle filter on a NerfCity env's field: ``reset()``, then ``step(image, rate, speed, dt)`` per frame.

    ``city``: an unwrapped NerfCity env (``NerfCityEnv``) whose scene's ``"surface"`` renderer is the map and whose
    road graph bounds the drivable area; its car camera (at ``supersample`` times ``size`` px square) takes the
    particles' views.
    After each frame, ``estimate`` (3,), ``spread`` [m], ``converged`` and ``best_score`` describe the cloud.
    """

    def __init__(self, city, config: MCLConfig = MCLConfig()) -> None:
        config = at_scale(config, city.scene.scale)  # the lengths left None, at the scene's scale
        self.city, self.config = city, config
        side = config.supersample * config.size
        self.camera = city.config.car_camera.intrinsics(side, side)
        self._draw = lambda n: drivable_poses(city.scene.road, n, self.rng, heading_std=0.3)
        self.reset()

    def reset(self, prior: np.ndarray | None = None, std: np.ndarray | None = None) -> None:
        """Forget the pose: particles anywhere on the drivable area; or, given a ``prior`` pose (3,) and its
        standard deviations ``std`` (3,) [m, m, rad] (a pose network's estimate), drawn around it."""
        self.rng = np.random.default_rng(self.config.seed)
        if prior is None:
            self.particles = self._draw(self.config.particles)
        else:
            if std is None or np.shape(prior) != (3,) or np.shape(std) != (3,):
                raise ConfigError(f"MapLocalizer.reset: a prior (3,) needs its std (3,), got {prior!r}, {std!r}")
            self.particles = prior + self.rng.normal(0.0, 1.0, (self.config.particles, 3)) * std
            self.particles[:, 2] = wrap_angle(self.particles[:, 2])
        self.converged_once = self.converged = False
        self.unconverged = 0
        self.best_score, self.spread = -1.0, float("inf")
        self.estimate = np.full(3, np.nan)

    # -- the filter --------------------------------------------------------------------------------------
    def predict(self, rate: float, speed: float, dt: float) -> None:
        """Move every particle by the odometry, with noise."""
        c, n = self.config, len(self.particles)
        dist = speed * dt
        yaw = self.particles[:, 2] + self.rng.normal(0.0, c.motion_yaw, n)
        heading = yaw + slip_from_yaw_rate(rate, speed, self.city.config.wheelbase)  # as odometry_step
        step = dist + self.rng.normal(0.0, c.motion_xy + 0.1 * abs(dist), n)
        self.particles[:, 0] += step * np.cos(heading)
        self.particles[:, 1] += step * np.sin(heading)
        self.particles[:, 2] = wrap_angle(yaw + rate * dt)

    def scores(self, target: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(N,) correlation of the field's view at each pose (N, 3) with the target descriptor (D,)."""
        c = self.config
        rgb, _ = self.city.scene.renderer("surface").render(self.city.camera_poses(poses), self.camera)
        return descriptors(rgb, c.size, c.metric) @ target

    def update(self, image: np.ndarray) -> np.ndarray:
        """Weight the particles by the car camera's ``image`` (H, W, 3) uint8, resample; returns the estimate (3,)."""
        c = self.config
        target = descriptors(image[None], c.size, c.metric)[0]
        score = self.scores(target, self.particles)
        self.best_score = float(score.max())
        w = np.exp((score - score.max()) / c.temperature)
        w /= w.sum()
        estimate = mean_pose(self.particles, w)
        spread = float(np.sqrt((w * ((self.particles[:, :2] - estimate[:2]) ** 2).sum(1)).sum()))
        converged = spread < c.converged
        self.unconverged = 0 if converged else self.unconverged + 1
        lost = self.converged_once and self.unconverged == c.patience
        if lost:
            self.unconverged = 0  # and again after as many frames if it is still lost
        self.converged_once |= converged
        n = c.tracking_particles if converged else c.particles
        keep = _systematic(w, n - int((c.relocalize if lost else c.inject) * n), self.rng)
        self.particles = np.concatenate([self.particles[keep], self._draw(n - len(keep))])
        if c.refine and converged:
            estimate = self.refine(target, estimate)
        self.estimate, self.spread, self.converged = estimate, spread, converged
        return estimate

    def refine(self, target: np.ndarray, estimate: np.ndarray) -> np.ndarray:
        """The best of a 3 x 3 x 3 grid of poses around ``estimate``, by correlation with ``target``."""
        c = self.config
        offsets = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)
        grid = estimate + offsets * np.array([c.refine_xy, c.refine_xy, c.refine_yaw])
        return grid[int(np.argmax(self.scores(target, grid)))]

    def step(self, image: np.ndarray, rate: float, speed: float, dt: float) -> np.ndarray:
        """One frame: predict by the odometry since the last frame, then update by ``image``. Returns (3,)."""
        self.predict(rate, speed, dt)
        return self.update(image)


def localize_drive(localizer: MapLocalizer, frames: np.ndarray, rate: np.ndarray, speed: np.ndarray,
                   dt: float, prior: np.ndarray | None = None,
                   std: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Run ``localizer`` (reset first, from no pose or around ``prior`` with ``std``: :meth:`MapLocalizer.reset`)
    over a drive's frames (T, H, W, 3) and odometry (T-1,) each. Returns the estimates (T, 3) and whether the
    cloud had converged at each frame (T,)."""
    localizer.reset(prior, std)
    out, conv = [localizer.update(frames[0])], [localizer.converged]
    for k in range(1, len(frames)):
        out.append(localizer.step(frames[k], rate[k - 1], speed[k - 1], dt))
        conv.append(localizer.converged)
    return np.array(out), np.array(conv)


def converged_from(error: np.ndarray, locked: float) -> int | None:
    """The first frame from which a localizer's position ``error`` (T,) [m] stays under ``locked``, or None."""
    bad = np.flatnonzero(error >= locked)
    if len(bad) == 0:
        return 0
    return None if bad[-1] == len(error) - 1 else int(bad[-1] + 1)


def _systematic(w: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` particles drawn by systematic resampling of weights ``w`` (summing to 1)."""
    positions = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(np.cumsum(w), positions), len(w) - 1)
