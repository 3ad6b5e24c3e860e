"""The simulated IMU: a gyro and a wheel-speed sensor measured along a true drive, and odometry alone.

Reads true poses (T, 3) [x [m], y [m], yaw [rad]] sampled every ``dt`` [s]; writes the gyro's yaw rates
[rad/s] and the wheel speeds [m/s] between them, (T-1,) each: noisy, the gyro with a constant bias and the
wheel speed with a scale error, both drawn once per drive from :class:`ImuConfig`'s seed. The EKF
(:mod:`nerfgym.agents.ekf`) and the map-based localizer integrate them; :func:`dead_reckoning` integrates
them alone, with the car's kinematic model (the poses are at mid-wheelbase, which slips sideways in a turn).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nerfgym.envs.car import slip_from_yaw_rate
from nerfgym.errors import ConfigError
from nerfgym.scale import check_scale, fill_at_scale, follows_scale
from nerfgym.town.routes import wrap_angle


@dataclass(frozen=True)
class ImuConfig:
    """The simulated IMU. Rates in rad/s, speeds in m/s; the speed noise follows ``scale`` unless given."""

    gyro_noise: float = 0.05
    """Standard deviation of the gyro's white noise per sample [rad/s]."""
    gyro_bias: float = 0.03
    """Standard deviation of the gyro's constant bias, drawn once per trajectory [rad/s]."""
    speed_noise: float = follows_scale(0.03)
    """Standard deviation of the wheel speed's white noise per sample [m/s; 0.03 at scale 1]."""
    speed_scale: float = 0.03
    """Standard deviation of the wheel speed's scale error, drawn once per trajectory."""
    seed: int = 0
    """Seed of the generator that draws the bias, the scale and the noise."""
    scale: float = 1.0
    """The scene's scale (:mod:`nerfgym.scale`), which the speed noise follows."""
    wheelbase: float | None = None
    """The car's wheelbase [m] (``CityConfig.wheelbase``), for the odometry: the poses are at mid-wheelbase
    (:func:`nerfgym.envs.car.bicycle_step`), which moves along the yaw plus the slip angle that the yaw rate and the
    speed imply (up to 19 deg at the racecar's full lock). None: along the yaw, a point that does not slip."""

    def __post_init__(self) -> None:
        fill_at_scale(self, check_scale(self.scale, "ImuConfig.scale"))
        if min(self.gyro_noise, self.gyro_bias, self.speed_noise, self.speed_scale) < 0:
            raise ConfigError(f"ImuConfig: noise levels must be >= 0, got {self}")
        if self.wheelbase is not None and not self.wheelbase > 0:
            raise ConfigError(f"ImuConfig.wheelbase: > 0 [m] or None expected, got {self.wheelbase!r}")


def simulate_imu(poses: np.ndarray, dt: float, config: ImuConfig = ImuConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Gyro yaw rate and wheel speed (T-1,) each, measured between consecutive true poses (T, 3)."""
    rng = np.random.default_rng(config.seed)
    true_rate = wrap_angle(np.diff(poses[:, 2])) / dt
    true_speed = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1) / dt
    bias, scale = rng.normal(0.0, config.gyro_bias), 1.0 + rng.normal(0.0, config.speed_scale)
    rate = true_rate + bias + rng.normal(0.0, config.gyro_noise, len(true_rate))
    speed = true_speed * scale + rng.normal(0.0, config.speed_noise, len(true_speed))
    return rate, speed


def dead_reckoning(start: np.ndarray, rate: np.ndarray, speed: np.ndarray, dt: float,
                   wheelbase: float | None = None) -> np.ndarray:
    """Poses (T, 3) integrated from ``start`` (3,) by the odometry (T-1,) each, as the EKF predicts when no
    estimate is used: odometry alone, the peer every fused track is judged against. ``wheelbase``: as
    :func:`odometry_step`."""
    out = [np.asarray(start, np.float64)]
    for w, v in zip(rate, speed, strict=True):
        out.append(odometry_step(out[-1], w, v, dt, wheelbase))
    return np.array(out)


def odometry_step(pose: np.ndarray, rate: float, speed: float, dt: float,
                  wheelbase: float | None = None) -> np.ndarray:
    """``pose`` (3,) moved by one reading of the yaw rate [rad/s] and the wheel speed [m/s] over ``dt`` [s], as
    :func:`nerfgym.envs.car.bicycle_step` moves the car: along the yaw plus the slip angle those readings imply on a
    car of ``wheelbase`` [m] (``ImuConfig.wheelbase``; None: along the yaw)."""
    x, y, yaw = pose
    heading = yaw if wheelbase is None else yaw + float(slip_from_yaw_rate(rate, speed, wheelbase))
    return np.array([x + speed * np.cos(heading) * dt, y + speed * np.sin(heading) * dt, wrap_angle(yaw + rate * dt)])
