"""``reset(options=...)`` of NerfCity-v0, checked where it enters: every value finite, in range, of the right
shape and type, and no unknown key.

Reads the options dict a caller hands ``reset`` (and the vector env's ``reset_mask``); returns a
:class:`ResetOptions` the fleet places the cars by. Every bad value raises a :class:`ConfigError` (a
``ValueError``) naming the option and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from nerfgym.envs.config import is_number
from nerfgym.errors import ConfigError

KEYS = ("start", "offset", "pose", "cars")


@dataclass(frozen=True)
class OptionLimits:
    """What the options are checked against: the route and the scene a fleet drives."""

    route_name: str
    """The route's name, for the messages."""
    route_length: float
    """Length of the route [m]: "start" lies in [0, route_length]."""
    offroad_lateral: float
    """Farthest lateral "offset" from the centre line [m] (``CityConfig.offroad_lateral``)."""
    xy_box: tuple[float, float, float, float]
    """(xmin, ymin, xmax, ymax) [m], world frame: the scene's extent, where a "pose" must lie."""
    traffic: int = 0
    """The env's number of other cars: "cars" places at most this many."""


@dataclass(frozen=True)
class ResetOptions:
    """One reset's checked options; None where the caller gave none."""

    start: float | str | None = None
    """"random" or a distance along the route [m]; None: the env's ``start`` option."""
    offset: tuple[float, float] | None = None
    """(lateral [m], left positive; heading [rad], counter-clockwise) from the centre line at the start."""
    pose: tuple[float, float, float] | None = None
    """(x [m], y [m], yaw [rad]) in the world frame: the car is placed there, not on the route."""
    cars: tuple[tuple[float, float], ...] = ()
    """((distance along the route [m], desired speed [m/s]), ...): other cars placed on the route (speed 0:
    parked); the rest of the traffic spawns at random."""

    @classmethod
    def parse(cls, options: Any, limits: OptionLimits) -> ResetOptions:
        """Check ``options`` (a dict with keys among "start", "offset", "pose", "cars", or None)."""
        if options is None:
            return cls()
        if not isinstance(options, Mapping):
            raise ConfigError(f"NerfCity reset: options={options!r}, expected a dict with keys among {KEYS} or None")
        unknown = set(options) - set(KEYS)
        if unknown:
            raise ConfigError(f"NerfCity reset: unknown option(s) {sorted(unknown, key=str)}; expected 'start', "
                              "'offset', 'pose', 'cars'")
        if "pose" in options and ("start" in options or "offset" in options):
            raise ConfigError("NerfCity reset: option 'pose' places the car anywhere; expected it without 'start' "
                              "and 'offset', which place it on the route")
        start: float | str | None = None
        offset: tuple[float, float] | None = None
        pose: tuple[float, float, float] | None = None
        if "start" in options:
            start = check_start(options["start"], limits, "NerfCity reset: option 'start'")
        if "offset" in options:
            lateral, heading = _reals("offset", options["offset"], 2, "(lateral [m], heading [rad])")
            if not (abs(lateral) <= limits.offroad_lateral and abs(heading) <= math.pi):
                raise ConfigError(f"NerfCity reset: option 'offset'={options['offset']!r}, expected lateral in "
                                  f"[-{limits.offroad_lateral}, {limits.offroad_lateral}] m (offroad_lateral) and "
                                  "heading in [-pi, pi] rad")
            offset = (lateral, heading)
        if "pose" in options:
            x, y, yaw = _reals("pose", options["pose"], 3, "(x [m], y [m], yaw [rad])")
            xmin, ymin, xmax, ymax = limits.xy_box
            if not (xmin <= x <= xmax and ymin <= y <= ymax):
                raise ConfigError(f"NerfCity reset: option 'pose'={options['pose']!r}, expected x in [{xmin:.2f}, "
                                  f"{xmax:.2f}] m and y in [{ymin:.2f}, {ymax:.2f}] m (the scene's extent)")
            pose = (x, y, yaw)
        cars: tuple[tuple[float, float], ...] = ()
        if "cars" in options:
            try:
                a = np.asarray(options["cars"], dtype=np.float64).reshape(-1, 2)
            except (ValueError, TypeError):
                a = np.full((1, 2), np.nan)
            ok = np.isfinite(a).all() and (a[:, 0] >= 0).all() and (a[:, 0] <= limits.route_length).all()
            if not (ok and (a[:, 1] >= 0).all() and len(a) <= limits.traffic):
                raise ConfigError(f"NerfCity reset: option 'cars'={options['cars']!r}, expected at most traffic="
                                  f"{limits.traffic} pairs (distance in [0, {limits.route_length:.2f}] m along route "
                                  f"{limits.route_name!r}, desired speed >= 0 m/s)")
            cars = tuple((float(d), float(v)) for d, v in a)
        return cls(start, offset, pose, cars)


def check_start(start: Any, limits: OptionLimits, what: str) -> float | str:
    """``start`` checked: "random", or a real distance [m] in [0, route length]; ``what`` names it in the error."""
    if isinstance(start, str) and start == "random":
        return start
    if is_number(start) and 0 <= start <= limits.route_length:
        return float(start)
    raise ConfigError(f"{what}={start!r}, expected 'random' or a distance in [0, {limits.route_length:.2f}] m along "
                      f"route {limits.route_name!r}")


def reset_mask(options: Any, n: int) -> tuple[np.ndarray, Any]:
    """The vector env's ``options["reset_mask"]`` checked ((n,) bool, every car when absent), and the other
    options."""
    if not (isinstance(options, Mapping) and "reset_mask" in options):
        return np.ones(n, bool), options
    rest = {k: v for k, v in options.items() if k != "reset_mask"}
    try:
        mask = np.asarray(options["reset_mask"])
    except ValueError:  # ragged
        mask = np.zeros(0)
    if mask.dtype != bool or mask.shape != (n,):
        raise ConfigError(f"NerfCity reset: option 'reset_mask'={options['reset_mask']!r}, expected a bool array "
                          f"of shape ({n},), one per sub-env")
    return mask, rest


def _reals(name: str, value: Any, n: int, what: str) -> tuple[float, ...]:
    """``value`` as n finite floats, or a ConfigError naming option ``name`` and ``what`` it holds."""
    try:
        a = np.asarray(value)
    except ValueError:  # ragged
        a = np.zeros(0)
    if not (a.shape == (n,) and a.dtype.kind in "iuf" and np.isfinite(a).all()):
        raise ConfigError(f"NerfCity reset: option {name!r}={value!r}, expected {n} finite numbers {what}")
    return tuple(float(v) for v in a)
