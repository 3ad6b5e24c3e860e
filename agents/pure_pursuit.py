"""Pure pursuit (Coulter 1992): steer the car onto the arc that reaches a point on the route ahead."""

from __future__ import annotations

import numpy as np

from nerfgym.town.routes import Route, wrap_angle


def pure_pursuit(route: Route, s: np.ndarray, xy: np.ndarray, yaw: np.ndarray, lookahead: float,
                 wheelbase: float) -> np.ndarray:
    """Steering angles (N,) [rad, left positive] for cars at xy (N, 2), yaw (N,), at route positions s (N,).

    The goal is the centre-line point ``lookahead`` metres further along the route.
    """
    goal, _ = route.at(np.asarray(s) + lookahead)
    delta = goal - xy
    alpha = wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - yaw)
    distance = np.maximum(np.hypot(delta[:, 0], delta[:, 1]), 1e-6)
    return np.arctan2(2.0 * wheelbase * np.sin(alpha), distance)


def expert_action(config, steering: np.ndarray) -> np.ndarray:
    """(N, A) float32 env actions for steering angles (N,) [rad] under a ``CityConfig``: the steering
    over ``max_steer``, and under ``control="steer_speed"`` the speed action that holds ``config.speed``."""
    out = [np.clip(steering / config.max_steer, -1, 1)]
    if config.control == "steer_speed":
        span = max(config.max_speed - config.min_speed, 1e-9)
        out.append(np.full(len(steering), np.clip(2 * (config.speed - config.min_speed) / span - 1, -1, 1)))
    return np.stack(out, -1).astype(np.float32)
