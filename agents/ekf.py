"""The extended Kalman filter that fuses the pose network's per-frame estimates with the IMU.

Reads pose estimates (T, 3) [x [m], y [m], yaw [rad]] (the pose network's, :mod:`nerfgym.agents.posenet`),
the IMU's yaw rates [rad/s] and wheel speeds [m/s] (T-1,) each (:mod:`nerfgym.agents.imu`) and the frame
interval ``dt`` [s]; writes the filtered poses (T, 3) and counts of what it did with the estimates. Its state
is x, y, yaw, the gyro's bias [rad/s] and the wheel speed's scale: the filter estimates both sensor errors.

:class:`PoseEKF` is the filter, a method per step (``predict``, ``update`` with ``calibrate``, ``admit``,
``trusted``, ``correct`` and ``reconsider``); :func:`track` runs it over a drive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nerfgym.agents.imu import ImuConfig, odometry_step
from nerfgym.agents.poses import mean_pose
from nerfgym.envs.car import slip_from_yaw_rate
from nerfgym.errors import ConfigError
from nerfgym.scale import check_scale, fill_at_scale, follows_scale
from nerfgym.town.routes import wrap_angle


@dataclass(frozen=True)
class EKFConfig:
    """Which of the network's estimates the filter uses, and when it restarts; ``max_std`` follows ``scale``."""

    gate: float = 16.3
    """Largest squared Mahalanobis distance of an estimate from the prediction that passes the gate
    (chi-square with 3 dof, 99.9%) [dimensionless]."""
    calibrate: int = 100
    """Frames [frames] from a known start over which the estimates' RMS error against the odometry alone is
    measured as their noise (0: the held-out floor alone)."""
    window: int = 20
    """Last estimates [frames] over which the share that passed the gate is counted; a quarter of it at least
    must have been seen before any estimate is used."""
    trust: float = 0.5
    """Share of the ``window``'s estimates that must have passed the gate for the network to be trusted."""
    max_std: float = follows_scale(0.7)
    """Largest measurement noise [m; 0.7 at scale 1] in x and y at which the network's estimates are used: a wider
    estimate says little the odometry does not, and may be biased."""
    reinit_after: int | None = 5
    """Rejections [frames] in a row after which the filter restarts onto them if they tell a consistent story
    (None: never)."""
    scale: float = 1.0
    """The scene's scale (:mod:`nerfgym.scale`), which ``max_std`` follows."""

    def __post_init__(self) -> None:
        fill_at_scale(self, check_scale(self.scale, "EKFConfig.scale"))
        if self.gate <= 0 or self.max_std <= 0 or not 0 <= self.trust <= 1:
            raise ConfigError(f"EKFConfig: gate > 0, max_std > 0 [m] and trust in [0, 1] expected, got {self}")
        if self.calibrate < 0 or self.window < 1 or (self.reinit_after is not None and self.reinit_after < 1):
            raise ConfigError(f"EKFConfig: calibrate >= 0, window >= 1 and reinit_after >= 1 or None [frames] "
                              f"expected, got {self}")


class PoseEKF:
    """The EKF: ``reset(pose, known)``, then ``step(estimate, rate, speed, dt)`` per frame.

    **Measurement noise.** ``meas_std`` (3,) [m, m, rad] is the network's error on held-out views of where it was
    trained (the field): a floor. From a known start the filter keeps the odometry alone beside it for
    ``config.calibrate`` frames (still accurate then) and takes the estimates' root-mean-square error against it
    so far as their noise where the car drives: an honest held-out error, with no ground truth. (A network trained
    on field views can be ten times worse in the real town than on held-out field views.) It fuses the estimates
    meanwhile, at the noise measured so far, behind the gate and the trust below. (Driving those frames on the
    odometry alone, as it did before, cost a good network its accuracy: the 10 s of drift, Baseline+IMU 3.1 deg
    against Baseline's 2.2 at ``--quick``, benchmarks/RESULTS.md 2026-12-25.)

    **Which estimates it uses.** One that updates the filter must

    * lie within ``config.gate`` of the prediction (Mahalanobis);
    * come while the network has earned trust: of the last ``config.window`` estimates (a quarter of them at
      least), a share ``config.trust`` passed the gate (a network that fails in this place disagrees with the
      motion most of the time);
    * and come from a network whose noise is at most ``config.max_std`` [m] in x and y: a wider estimate says
      little the odometry does not (it drifts 0.6-0.9 m RMSE over a 44 s drive), and what it says may be biased
      (a network that learnt little answers near the town's middle wherever the car is). At 1.0, a network
      0.95 m off made the filter 0.05 m worse than the odometry in one of six `--quick` runs
      (benchmarks/RESULTS.md).

    A network that outputs noise, or one that fails in the town, is thus not used, and the filter gives
    :func:`~nerfgym.agents.imu.dead_reckoning`'s poses.

    **Restarts.** After ``config.reinit_after`` rejections in a row it restarts only if those rejected estimates
    agree with each other once each is carried to now by the odometry since its frame (all within the gate of
    their mean): a consistent story, not one outlier, is what it restarts onto.

    ``imu`` (:class:`~nerfgym.agents.imu.ImuConfig`, the simulated sensor's) gives the process noise and the priors of
    the bias and the scale. After each frame, ``pose`` (3,) is the filter's estimate and ``stats()`` its counts.
    """

    H = np.eye(3, 5)  # the estimates measure x, y and yaw

    def __init__(self, meas_std: np.ndarray, imu: ImuConfig = ImuConfig(), config: EKFConfig = EKFConfig()) -> None:
        self.floor = np.asarray(meas_std, np.float64)
        self.imu, self.config = imu, config
        self.Q = np.diag([imu.speed_noise**2, imu.gyro_noise**2])  # of the wheel speed [m/s] and the gyro [rad/s]

    def reset(self, pose: np.ndarray, known: bool = True) -> None:
        """Start at ``pose`` (3,): a known pose (then calibrate first) or else the first estimate (no calibration,
        its noise the floor)."""
        self.R = np.diag(self.floor**2)
        self.x = np.array([*pose, 0.0, 1.0])
        self.P = np.diag([*(np.full(3, 1e-6) if known else np.diag(self.R)), self.imu.gyro_bias**2 + 1e-6,
                          self.imu.speed_scale**2 + 1e-6])
        self.to_calibrate = self.config.calibrate if known else 0
        self.odometry = self.x[:3].copy()  # the odometry alone from the known start, while it calibrates
        self.errors: list[np.ndarray] = []  # the estimates' errors against it
        self.passed: list[bool] = []  # whether each of the last ``window`` estimates passed the gate
        self.streak: list[tuple[np.ndarray, np.ndarray]] = []  # rejected estimates in a row, with the pose then
        self.counts = {"used": 0, "rejected": 0, "distrusted": 0, "restarts": 0}

    @property
    def pose(self) -> np.ndarray:
        """(3,) the filter's pose [x, y, yaw]."""
        return self.x[:3].copy()

    def predict(self, rate: float, speed: float, dt: float) -> None:
        """Move by the bias-corrected yaw rate [rad/s] and the scaled wheel speed [m/s] over ``dt`` [s], as
        :func:`~nerfgym.agents.imu.odometry_step` does (along the yaw plus the slip angle on ``imu.wheelbase``)."""
        x, F, G = self.motion(self.x, rate, speed, dt)
        self.x, self.P = x, F @ self.P @ F.T + G @ self.Q @ G.T
        if len(self.errors) < self.to_calibrate:
            self.odometry = odometry_step(self.odometry, rate, speed, dt, self.imu.wheelbase)

    def motion(self, x: np.ndarray, rate: float, speed: float, dt: float) -> tuple[np.ndarray, ...]:
        """The state (5,) after one odometry reading from state ``x`` (5,), and its Jacobians by the state (5, 5) and
        by the readings (the wheel speed, the yaw rate; 5, 2)."""
        v, w = x[4] * speed, rate - x[3]
        beta, arm, tan = self._slip(w, v)
        c, s = np.cos(x[2] + beta), np.sin(x[2] + beta)
        out = x + np.array([v * c * dt, v * s * dt, w * dt, 0.0, 0.0])
        out[2] = wrap_angle(out[2])
        F = np.eye(5)  # the slip's share: d beta / d w = arm / v, d beta / d v = -tan / v
        F[0, 2], F[1, 2], F[2, 3] = -v * s * dt, v * c * dt, -dt
        F[0, 3], F[1, 3] = s * arm * dt, -c * arm * dt
        F[0, 4], F[1, 4] = speed * (c + s * tan) * dt, speed * (s - c * tan) * dt
        G = np.array([[x[4] * (c + s * tan) * dt, -s * arm * dt], [x[4] * (s - c * tan) * dt, c * arm * dt],
                      [0.0, dt], [0.0, 0.0], [0.0, 0.0]])
        return out, F, G

    def _slip(self, w: float, v: float) -> tuple[float, float, float]:
        """The slip angle beta [rad] that the yaw rate ``w`` [rad/s] at speed ``v`` [m/s] imply on ``imu.wheelbase``
        (:func:`~nerfgym.envs.car.slip_from_yaw_rate`), with half the wheelbase over cos(beta) and tan(beta): zeros
        without a wheelbase, and both zero where beta is clipped."""
        if self.imu.wheelbase is None:
            return 0.0, 0.0, 0.0
        beta = float(slip_from_yaw_rate(w, v, self.imu.wheelbase))
        if v == 0 or abs(w * self.imu.wheelbase / 2) >= abs(v):
            return beta, 0.0, 0.0
        return beta, self.imu.wheelbase / 2 / np.cos(beta), float(np.tan(beta))

    def update(self, estimate: np.ndarray) -> None:
        """Take the network's ``estimate`` (3,) of the pose now: measure its error against the odometry while
        calibrating; fuse it if it passes the gate and the network is trusted, or weigh a restart if it does not
        pass."""
        if len(self.errors) < self.to_calibrate:
            self.calibrate(_difference(estimate, self.odometry))
        innovation = _difference(estimate, self.x[:3])
        S = self.H @ self.P @ self.H.T + self.R
        if self.admit(innovation, S):
            self.streak = []
            if self.trusted():
                self.correct(innovation, S)
                self.counts["used"] += 1
            else:
                self.counts["distrusted"] += 1
        else:
            self.counts["rejected"] += 1
            self.reconsider(estimate)

    def calibrate(self, error: np.ndarray) -> None:
        """Count one more estimate's error (3,) against the odometry into the measurement noise of x and y, never
        below the floor. The yaw's stays the floor: against the odometry it would measure the gyro (its bias, 0.03
        rad/s, and its random walk, 3 deg over 10 s), not a network good to 1 deg."""
        self.errors.append(error)
        xy = np.mean(np.square(self.errors)[:, :2], axis=0)
        self.R = np.diag(np.maximum(self.floor**2, [*xy, 0.0]))

    def admit(self, innovation: np.ndarray, S: np.ndarray) -> bool:
        """Whether ``innovation`` (3,) passes the gate, by its covariance ``S`` (3, 3); kept in the window."""
        ok = bool(innovation @ np.linalg.solve(S, innovation) <= self.config.gate)
        self.passed = (self.passed + [ok])[-self.config.window:]
        return ok

    def trusted(self) -> bool:
        """Whether the network is informative and has passed the gate often enough of late."""
        c = self.config
        seen = len(self.passed) >= max(1, c.window // 4)
        return bool(self.informative() and seen and np.mean(self.passed) >= c.trust)

    def informative(self) -> bool:
        """Whether the estimates' noise in x and y is at most ``config.max_std``."""
        return bool(np.sqrt(max(self.R[0, 0], self.R[1, 1])) <= self.config.max_std)

    def correct(self, innovation: np.ndarray, S: np.ndarray) -> None:
        """The Kalman update by ``innovation`` (3,) of covariance ``S`` (3, 3)."""
        K = self.P @ self.H.T @ np.linalg.inv(S)
        self.x = self.x + K @ innovation
        self.x[2] = wrap_angle(self.x[2])
        self.P = (np.eye(5) - K @ self.H) @ self.P

    def reconsider(self, estimate: np.ndarray) -> None:
        """Add a rejected ``estimate`` (3,) to the streak; restart onto the streak if it is long and consistent,
        and the network informative."""
        n = self.config.reinit_after
        self.streak = (self.streak + [(estimate.copy(), self.pose)])[-(n or 1):]
        if n is None or len(self.streak) < n or not self.informative():
            return
        story = np.array([_carried(e, then, self.x[:3]) for e, then in self.streak])
        centre = mean_pose(story)
        gap = story - centre
        gap[:, 2] = wrap_angle(gap[:, 2])
        if np.all(np.einsum("ni,ij,nj->n", gap, np.linalg.inv(self.R), gap) <= self.config.gate):
            self.x[:3], self.P[:3, :], self.P[:, :3] = centre, 0.0, 0.0
            self.P[:3, :3] = self.R / len(self.streak)
            self.counts["restarts"] += 1
            self.passed, self.streak = [True] * len(self.streak), []  # the story agreed with the motion

    def step(self, estimate: np.ndarray, rate: float, speed: float, dt: float) -> np.ndarray:
        """One frame: predict by the odometry since the last frame, then update by ``estimate``. Returns (3,)."""
        self.predict(rate, speed, dt)
        self.update(estimate)
        return self.pose

    def stats(self) -> dict:
        """Counts of used, rejected and distrusted estimates and restarts, the bias [rad/s] and scale estimates,
        and the measurement noise [m, m, rad] in use (``meas_std``)."""
        return {**self.counts, "gyro_bias_estimate": float(self.x[3]), "speed_scale_estimate": float(self.x[4]),
                "meas_std": np.sqrt(np.diag(self.R)).tolist()}


def track(ekf: PoseEKF, measured: np.ndarray, rate: np.ndarray, speed: np.ndarray, dt: float,
          start: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Run ``ekf`` over a drive: estimates (T, 3), odometry (T-1,) each, ``dt`` [s]. It starts at ``start`` (3,),
    a known pose, or else at the first estimate (with no calibration). Returns the filtered poses (T, 3) and
    :meth:`PoseEKF.stats`."""
    ekf.reset(measured[0] if start is None else start, known=start is not None)
    out = [ekf.pose]
    for k in range(len(rate)):
        out.append(ekf.step(measured[k + 1], rate[k], speed[k], dt))
    return np.array(out), ekf.stats()


def _difference(pose: np.ndarray, other: np.ndarray) -> np.ndarray:
    """``pose - other`` (3,), the yaw wrapped."""
    d = pose - other
    d[2] = wrap_angle(d[2])
    return d


def _carried(estimate: np.ndarray, then: np.ndarray, now: np.ndarray) -> np.ndarray:
    """Where ``estimate`` (3,), a pose hypothesis at the time the filter stood at ``then``, puts the car now
    that the filter has moved by odometry to ``now``: the same motion, in the car's frame, applied to it."""
    c, s = np.cos(then[2]), np.sin(then[2])
    dx, dy = now[0] - then[0], now[1] - then[1]
    fwd, left = c * dx + s * dy, -s * dx + c * dy
    c, s = np.cos(estimate[2]), np.sin(estimate[2])
    return np.array([estimate[0] + c * fwd - s * left, estimate[1] + s * fwd + c * left,
                     wrap_angle(estimate[2] + now[2] - then[2])])
