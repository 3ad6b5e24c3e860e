"""The env's action encoding (steering and speed <-> ``Box(-1, 1)``) and pure pursuit, the steering law
the expert, the perturbation labels and ``info["expert_action"]`` share.

Encoding and decoding sit side by side so that the expert's actions are, by construction, what the
env's step reads back.
"""

from __future__ import annotations

import numpy as np

from nerfgym.envs.car import bicycle_step
from nerfgym.town.routes import Route, wrap_angle


def pure_pursuit(route: Route, s: np.ndarray, xy: np.ndarray, yaw: np.ndarray, lookahead: float,
                 wheelbase: float) -> np.ndarray:
    """Steering angles (N,) [rad, left positive] for cars at xy (N, 2), yaw (N,), at route positions s (N,).

    Pure pursuit (Coulter 1992): the car steers onto the arc that reaches the centre-line point
    ``lookahead`` metres further along the route.
    """
    goal, _ = route.at(np.asarray(s) + lookahead)
    delta = goal - xy
    alpha = wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - yaw)
    distance = np.maximum(np.hypot(delta[:, 0], delta[:, 1]), 1e-6)
    return np.arctan2(2.0 * wheelbase * np.sin(alpha), distance)


def steer_toward(config, steer: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The steering angles (N,) [rad] a step later, from ``steer`` towards ``target`` (N,) at most ``steer_rate``."""
    limit = config.steer_rate * config.dt
    return steer + np.clip(target - steer, -limit, limit)


def drive_ahead(config, route: Route, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, steer: np.ndarray,
                speed: np.ndarray, s: np.ndarray,
                actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where cars at (x, y, yaw) (N,) steering ``steer`` at ``speed`` (N,), ``s`` (N,) [m] along ``route``, will be
    after the actions (N, K, A) each drive a step, as the env's step moves them (without the real car's errors):
    xy (N, 2), yaw (N,) and s (N,). With K the env's latency in steps, that is where a command given now lands."""
    for k in range(actions.shape[1]):
        target, commanded = decode_action(config, actions[:, k])
        steer = steer_toward(config, steer, target)
        speed = speed if commanded is None else commanded
        x, y, yaw = bicycle_step(x, y, yaw, speed, steer, config.dt, config.wheelbase)
    xy = np.stack([x, y], -1)
    if actions.shape[1]:
        hint = np.minimum(np.searchsorted(route.s, s), len(route.s) - 1)
        idx, _ = route.project(xy, hint, reach=float(np.max(speed)) * config.dt * actions.shape[1])
        s = route.s[idx]
    return xy, yaw, s


def lookahead_at(config, lookahead: float, speed: np.ndarray | float) -> np.ndarray:
    """The pure-pursuit lookahead [m] at ``speed`` (N,) [m/s] under a ``CityConfig``: ``lookahead`` up to the
    config's cruising ``speed``, then in proportion to speed (a fixed look-ahead time), so that a fast car does not
    chase a point it passes within a step."""
    return lookahead * np.maximum(1.0, np.asarray(speed, dtype=np.float64) / config.speed)


def encode_action(config, steering: np.ndarray, speed: np.ndarray | float | None = None) -> np.ndarray:
    """(N, A) float32 env actions for steering angles (N,) [rad] under a ``CityConfig``: the steering
    over ``max_steer``, and under ``control="steer_speed"`` the speed action for ``speed`` (N,) [m/s] (default:
    ``config.speed``)."""
    out = [np.clip(steering / config.max_steer, -1, 1)]
    if config.control == "steer_speed":
        span = max(config.max_speed - config.min_speed, 1e-9)
        target = config.speed if speed is None else speed
        out.append(np.broadcast_to(np.clip(2 * (target - config.min_speed) / span - 1, -1, 1), steering.shape))
    return np.stack(out, -1).astype(np.float32)


def decode_action(config, action: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Clipped actions (N, A) in [-1, 1] -> steering targets (N,) [rad] and, under ``control="steer_speed"``,
    speeds (N,) [m/s] (None under "steer"): the inverse of :func:`encode_action`."""
    steering = action[:, 0] * config.max_steer
    if config.control != "steer_speed":
        return steering, None
    return steering, config.min_speed + 0.5 * (action[:, 1] + 1.0) * (config.max_speed - config.min_speed)
