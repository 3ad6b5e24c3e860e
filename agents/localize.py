"""Localization, the paper's second task: regress the car's pose from one image, and fuse it with an IMU.

The pose network is the paper's network with a pose head (x, y, cos yaw, sin yaw; L2 loss),
trained on field views at poses drawn over every lane of the road graph, both directions and the
intersections' connecting lanes included. An extended Kalman filter then fuses its per-frame
estimates with a simulated IMU: a gyro (yaw rate, with noise and a constant bias) and a
wheel-speed sensor (with noise and a scale error); the filter estimates the bias and the scale.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

import numpy as np
import torch

from nerfgym.agents.bc import BCConfig, fit_network, load_network, save_network
from nerfgym.agents.models import DriveNet
from nerfgym.errors import ConfigError
from nerfgym.town.roads import sample_lane_points
from nerfgym.town.routes import wrap_angle

POSE_FORMAT, POSE_VERSION = "nerfgym.pose_net", 1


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


def pose_targets(poses: np.ndarray, centre, scale: float) -> np.ndarray:
    """Poses (N, 3) -> the network's outputs (N, 4): x, y scaled into about [-1, 1], cos yaw, sin yaw."""
    xy = (poses[:, :2] - np.asarray(centre)) / scale
    return np.concatenate([xy, np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])], 1).astype(np.float32)


class PoseNet:
    """The pose network: images (N, H, W, 3) uint8 -> poses (N, 3) [x, y, yaw] in the world."""

    def __init__(self, net: DriveNet, config: dict) -> None:
        self.net, self.config = net.eval(), config
        self.centre, self.scale = np.asarray(config["centre"], np.float64), float(config["scale"])

    def predict(self, images: np.ndarray, batch: int = 256) -> np.ndarray:
        images = np.asarray(images)
        single = images.ndim == 3
        images = images[None] if single else images
        with torch.no_grad():
            out = np.concatenate([self.net(torch.from_numpy(np.ascontiguousarray(images[a:a + batch]))).numpy()
                                  for a in range(0, len(images), batch)]).astype(np.float64)
        poses = np.stack([out[:, 0] * self.scale + self.centre[0], out[:, 1] * self.scale + self.centre[1],
                          np.arctan2(out[:, 3], out[:, 2])], -1)
        return poses[0] if single else poses

    def error_std(self, images: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(3,) root-mean-square error [m, m, rad] of x, y and yaw on held-out (images, true poses): the
        measurement noise an EKF can assume."""
        err = self.predict(images) - poses
        err[:, 2] = wrap_angle(err[:, 2])
        return np.sqrt(np.mean(err**2, axis=0))

    def save(self, path: str | os.PathLike) -> None:
        save_network(path, POSE_FORMAT, POSE_VERSION, self.net, self.config)

    @classmethod
    def load(cls, path: str | os.PathLike) -> PoseNet:
        return cls(*load_network(path, POSE_FORMAT, POSE_VERSION, "pose network"))


def train_pose(images: np.ndarray, poses: np.ndarray, bounds: tuple[float, float, float, float],
               config: BCConfig | None = None, progress: bool = True) -> tuple[PoseNet, list[dict]]:
    """Fit the pose network to (images (N, H, W, 3) uint8, poses (N, 3)); ``bounds`` (x0, y0, x1, y1) of the
    town set the position scaling. Returns the network and per-epoch losses."""
    config = config or BCConfig()
    centre = [(bounds[0] + bounds[2]) / 2, (bounds[1] + bounds[3]) / 2]
    scale = max(bounds[2] - bounds[0], bounds[3] - bounds[1]) / 2
    cfg = {**asdict(config), "image_shape": list(np.shape(images)[1:3]), "samples": len(images),
           "centre": centre, "scale": scale}
    targets = pose_targets(np.asarray(poses, np.float64), centre, scale)
    net, history = fit_network(images, targets, config, "l2", progress, "pose")
    cfg["history"] = history
    return PoseNet(net, cfg), history


@dataclass(frozen=True)
class ImuConfig:
    """The simulated IMU. Rates in rad/s, speeds in m/s."""

    gyro_noise: float = 0.05
    """Standard deviation of the gyro's white noise per sample [rad/s]."""
    gyro_bias: float = 0.03
    """Standard deviation of the gyro's constant bias, drawn once per trajectory [rad/s]."""
    speed_noise: float = 0.03
    """Standard deviation of the wheel speed's white noise per sample [m/s]."""
    speed_scale: float = 0.03
    """Standard deviation of the wheel speed's scale error, drawn once per trajectory."""
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.gyro_noise, self.gyro_bias, self.speed_noise, self.speed_scale) < 0:
            raise ConfigError(f"ImuConfig: noise levels must be >= 0, got {self}")


def simulate_imu(poses: np.ndarray, dt: float, config: ImuConfig = ImuConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Gyro yaw rate and wheel speed (T-1,) each, measured between consecutive true poses (T, 3)."""
    rng = np.random.default_rng(config.seed)
    true_rate = wrap_angle(np.diff(poses[:, 2])) / dt
    true_speed = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1) / dt
    bias, scale = rng.normal(0.0, config.gyro_bias), 1.0 + rng.normal(0.0, config.speed_scale)
    rate = true_rate + bias + rng.normal(0.0, config.gyro_noise, len(true_rate))
    speed = true_speed * scale + rng.normal(0.0, config.speed_noise, len(true_speed))
    return rate, speed


def mean_pose(poses: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Weighted mean pose (3,) of poses (N, 3), by weights ``w`` (N,) summing to 1 (None: equal): the mean
    position and the circular mean yaw."""
    w = np.full(len(poses), 1.0 / len(poses)) if w is None else w
    yaw = np.arctan2((w * np.sin(poses[:, 2])).sum(), (w * np.cos(poses[:, 2])).sum())
    return np.array([(w * poses[:, 0]).sum(), (w * poses[:, 1]).sum(), yaw])


def dead_reckoning(start: np.ndarray, rate: np.ndarray, speed: np.ndarray, dt: float) -> np.ndarray:
    """Poses (T, 3) integrated from ``start`` (3,) by the odometry (T-1,) each, as :func:`ekf_track` predicts
    when no estimate is used: odometry alone, the peer every fused track is judged against."""
    out = [np.asarray(start, np.float64)]
    for w, v in zip(rate, speed, strict=True):
        x, y, yaw = out[-1]
        out.append(np.array([x + v * np.cos(yaw) * dt, y + v * np.sin(yaw) * dt, wrap_angle(yaw + w * dt)]))
    return np.array(out)


def _carried(estimate: np.ndarray, then: np.ndarray, now: np.ndarray) -> np.ndarray:
    """Where ``estimate`` (3,), a pose hypothesis at the time the filter stood at ``then``, puts the car now
    that the filter has moved by odometry to ``now``: the same motion, in the car's frame, applied to it."""
    c, s = np.cos(then[2]), np.sin(then[2])
    dx, dy = now[0] - then[0], now[1] - then[1]
    fwd, left = c * dx + s * dy, -s * dx + c * dy
    c, s = np.cos(estimate[2]), np.sin(estimate[2])
    return np.array([estimate[0] + c * fwd - s * left, estimate[1] + s * fwd + c * left,
                     wrap_angle(estimate[2] + now[2] - then[2])])


def ekf_track(measured: np.ndarray, rate: np.ndarray, speed: np.ndarray, dt: float, meas_std: np.ndarray,
              imu: ImuConfig = ImuConfig(), gate: float = 16.3, start: np.ndarray | None = None,
              calibrate: int = 100, window: int = 20, trust: float = 0.5, max_std: float = 0.7,
              reinit_after: int | None = 5) -> tuple[np.ndarray, dict]:
    """Fuse per-frame pose estimates (T, 3) with the IMU's (T-1,) rates and speeds in an EKF.

    State: x, y, yaw, the gyro bias and the wheel speed's scale. Prediction integrates the scaled wheel
    speed along the heading and the bias-corrected yaw rate.

    **Measurement noise.** ``meas_std`` (3,) [m, m, rad] is the network's error on held-out views of where it
    was trained (the field): a floor. From a known ``start`` the filter first drives ``calibrate`` frames on
    the odometry alone, which is still accurate then, and takes the estimates' root-mean-square error against
    it as their noise where the car drives: an honest held-out error, with no ground truth. (A network trained
    on field views can be ten times worse in the real town than on held-out field views.)

    **Which estimates it uses.** One that updates the filter must

    * lie within ``gate`` of the prediction (Mahalanobis, chi-square with 3 dof, 99.9%);
    * come while the network has earned trust: of the last ``window`` estimates (a quarter of them at least),
      a share ``trust`` passed the gate (a network that fails in this place disagrees with the motion most of
      the time);
    * and come from a network whose noise is at most ``max_std`` [m] in x and y: a wider estimate says little
      the odometry does not (it drifts 0.6-0.9 m RMSE over a 44 s drive), and what it says may be biased (a
      network that learnt little answers near the town's middle wherever the car is). At 1.0, a network 0.95 m
      off made the filter 0.05 m worse than the odometry in one of six `--quick` runs (benchmarks/RESULTS.md).

    A network that outputs noise, or one that fails in the town, is thus not used, and the filter gives
    :func:`dead_reckoning`'s poses.

    **Start and restarts.** The filter starts at ``start`` (3,), a known pose, or else at the first estimate
    (with no calibration). After ``reinit_after`` rejections in a row (None: never) it restarts only if those
    rejected estimates agree with each other once each is carried to now by the odometry since its frame (all
    within the gate of their mean): a consistent story, not one outlier, is what it restarts onto.

    Returns the filtered poses (T, 3) and counts of used, rejected and distrusted estimates and restarts,
    the final bias and scale, and the measurement noise it used (``meas_std``).
    """
    R = np.diag(np.asarray(meas_std, np.float64) ** 2)
    x = np.array([*(measured[0] if start is None else start), 0.0, 1.0])
    P = np.diag([*(np.diag(R) if start is None else np.full(3, 1e-6)), imu.gyro_bias**2 + 1e-6,
                 imu.speed_scale**2 + 1e-6])
    H = np.eye(3, 5)
    Q = np.diag([imu.speed_noise**2, imu.gyro_noise**2])
    calibrate = calibrate if start is not None else 0
    errors: list[np.ndarray] = []  # the estimates' errors against the odometry while it calibrates
    passed: list[bool] = []  # whether each of the last ``window`` estimates passed the gate
    streak: list[tuple[np.ndarray, np.ndarray]] = []  # the rejected estimates in a row, with the filter's pose then
    out, used, rejected, distrusted, restarts = [x[:3].copy()], 0, 0, 0, 0
    for k in range(len(rate)):
        c, s = np.cos(x[2]), np.sin(x[2])
        v, w = x[4] * speed[k], rate[k] - x[3]
        x = x + np.array([v * c * dt, v * s * dt, w * dt, 0.0, 0.0])
        x[2] = wrap_angle(x[2])
        F = np.eye(5)
        F[0, 2], F[1, 2], F[2, 3] = -v * s * dt, v * c * dt, -dt
        F[0, 4], F[1, 4] = speed[k] * c * dt, speed[k] * s * dt
        G = np.array([[x[4] * c * dt, 0.0], [x[4] * s * dt, 0.0], [0.0, dt], [0.0, 0.0], [0.0, 0.0]])
        P = F @ P @ F.T + G @ Q @ G.T
        innovation = measured[k + 1] - x[:3]
        innovation[2] = wrap_angle(innovation[2])
        if k < calibrate:
            errors.append(innovation)
            if k == calibrate - 1 or k == len(rate) - 1:
                R = np.diag(np.maximum(np.diag(R), np.mean(np.square(errors), axis=0)))
            out.append(x[:3].copy())
            continue
        S = H @ P @ H.T + R
        ok = bool(innovation @ np.linalg.solve(S, innovation) <= gate)
        passed = (passed + [ok])[-window:]
        if ok:
            streak = []
            informative = np.sqrt(max(R[0, 0], R[1, 1])) <= max_std
            if informative and len(passed) >= max(1, window // 4) and np.mean(passed) >= trust:
                K = P @ H.T @ np.linalg.inv(S)
                x = x + K @ innovation
                x[2] = wrap_angle(x[2])
                P = (np.eye(5) - K @ H) @ P
                used += 1
            else:
                distrusted += 1
        else:
            rejected += 1
            streak = (streak + [(measured[k + 1].copy(), x[:3].copy())])[-(reinit_after or 1):]
            if reinit_after is not None and len(streak) >= reinit_after:
                story = np.array([_carried(e, then, x[:3]) for e, then in streak])
                centre = mean_pose(story)
                gap = story - centre
                gap[:, 2] = wrap_angle(gap[:, 2])
                if np.all(np.einsum("ni,ij,nj->n", gap, np.linalg.inv(R), gap) <= gate):
                    x[:3], P[:3, :], P[:, :3], restarts = centre, 0.0, 0.0, restarts + 1
                    P[:3, :3] = R / len(streak)
                    passed, streak = [True] * len(streak), []  # the story agreed with the motion
        out.append(x[:3].copy())
    return np.array(out), {"used": used, "rejected": rejected, "distrusted": distrusted, "restarts": restarts,
                           "gyro_bias_estimate": float(x[3]), "speed_scale_estimate": float(x[4]),
                           "meas_std": np.sqrt(np.diag(R)).tolist()}


def pose_rmse(estimate: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Position RMSE [m] and yaw RMSE [deg] of poses (T, 3) against the truth (T, 3)."""
    d = np.linalg.norm(estimate[:, :2] - truth[:, :2], axis=1)
    dyaw = wrap_angle(estimate[:, 2] - truth[:, 2])
    return {"position_rmse_m": float(np.sqrt(np.mean(d**2))),
            "yaw_rmse_deg": float(np.degrees(np.sqrt(np.mean(dyaw**2))))}
