"""NerfCity-v0's reward: a pure function of one step's progress, the car's errors and whether it crashed.

Reads the reward weights of a ``CityConfig`` (``speed``, ``dt``, ``lateral_weight``, ``heading_weight``,
``crash_penalty``); writes nothing. The fleet calls it for every car after each step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from nerfgym.envs.config import CityConfig


def reward(config: CityConfig, progress: np.ndarray, lateral: np.ndarray, heading_error: np.ndarray,
           crash: np.ndarray, lane_width: float) -> np.ndarray:
    """The reward (N,) of N cars after one step.

    progress: (N,) [m] gained along the route this step; lateral: (N,) [m] from the centre line;
    heading_error: (N,) [rad] against the route's heading; crash: (N,) bool (off the road or the route,
    or into a house); lane_width [m].

    Progress counts in units of the distance driven per step at ``config.speed`` (about +1 per step on
    the centre line); minus ``lateral_weight * (lateral / lane_width)^2``, minus ``heading_weight *
    heading_error^2``, minus ``crash_penalty`` on a crash.
    """
    c = config
    return (progress / (c.speed * c.dt) - c.lateral_weight * (lateral / lane_width) ** 2
            - c.heading_weight * heading_error**2 - c.crash_penalty * crash)
