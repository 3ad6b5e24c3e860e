"""Car poses [x, y, yaw] for localization: drawn over the road graph or along a route, averaged, scored.

Reads a road graph (:class:`~nerfgym.town.roads.RoadNetwork`) or a :class:`~nerfgym.town.routes.Route` and a
generator; writes nothing. A pose is (3,) float64 [x [m], y [m], yaw [rad]] in the world frame (x east, y
north, yaw counter-clockwise from east), N of them (N, 3). The pose network trains on views rendered at these
poses; the EKF and the map-based localizer average and score them.
"""

from __future__ import annotations

import numpy as np

from nerfgym.town.roads import sample_lane_points
from nerfgym.town.routes import wrap_angle


def drivable_poses(road, n: int, rng: np.random.Generator, heading_std: float = 0.15,
                   lateral_share: float = 0.9) -> np.ndarray:
    """(n, 3) car poses [x, y, yaw] drawn uniformly over the road graph's lanes (by length).

    The lateral offset is uniform over ``lateral_share`` of the lane width, and the heading follows the
    lane's with Gaussian noise of ``heading_std`` [rad].
    """
    xy, heading = sample_lane_points(road, n, rng, lateral_share)
    return np.concatenate([xy, wrap_angle(heading + rng.normal(0.0, heading_std, n))[:, None]], 1)


def route_poses(route, n: int, rng: np.random.Generator, lane_width: float, heading_std: float = 0.15,
                lateral_share: float = 0.9) -> np.ndarray:
    """(n, 3) car poses [x, y, yaw] drawn uniformly along a :class:`~nerfgym.town.routes.Route`, spread across
    the lane (``lane_width`` [m]) and in heading as :func:`drivable_poses` spreads them over every lane: the
    poses a person driving the route records, as the paper's training data were."""
    s = rng.uniform(0.0, route.length, n)
    xy, heading = route.offset(s, rng.uniform(-0.5, 0.5, n) * lateral_share * lane_width)
    return np.concatenate([xy, wrap_angle(heading + rng.normal(0.0, heading_std, n))[:, None]], 1)


def mean_pose(poses: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Weighted mean pose (3,) of poses (N, 3), by weights ``w`` (N,) summing to 1 (None: equal): the mean
    position and the circular mean yaw."""
    w = np.full(len(poses), 1.0 / len(poses)) if w is None else w
    yaw = np.arctan2((w * np.sin(poses[:, 2])).sum(), (w * np.cos(poses[:, 2])).sum())
    return np.array([(w * poses[:, 0]).sum(), (w * poses[:, 1]).sum(), yaw])


def pose_rmse(estimate: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Position RMSE [m] and yaw RMSE [deg] (the body's yaw against the truth's) of poses (T, 3) against the
    truth (T, 3)."""
    d = np.linalg.norm(estimate[:, :2] - truth[:, :2], axis=1)
    dyaw = wrap_angle(estimate[:, 2] - truth[:, 2])
    return {"position_rmse_m": float(np.sqrt(np.mean(d**2))),
            "yaw_rmse_deg": float(np.degrees(np.sqrt(np.mean(dyaw**2))))}
