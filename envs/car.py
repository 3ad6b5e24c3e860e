"""The car: highway-env's kinematic bicycle model at 1/10 scale, stepped for many cars at once."""

from __future__ import annotations

import numpy as np


def slip_angle(steering: np.ndarray) -> np.ndarray:
    """The angle [rad] between the direction of travel at mid-wheelbase and the body's yaw."""
    return np.arctan(0.5 * np.tan(steering))


def bicycle_step(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, speed: np.ndarray, steering: np.ndarray,
                 dt: float, wheelbase: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of highway-env's ``Vehicle.step`` (no acceleration), for arrays of cars.

    The reference point is the middle of the wheelbase; ``beta`` is the slip angle there:
    ``beta = atan(tan(steering) / 2)``, the position moves along ``yaw + beta`` and the yaw turns at
    ``speed sin(beta) / (wheelbase / 2)``. highway-env's own ``Vehicle`` also searches every lane for
    the closest after each step (611 steps/s on an 8x8 grid); the env tracks its route instead.
    """
    beta = slip_angle(steering)
    x = x + speed * np.cos(yaw + beta) * dt
    y = y + speed * np.sin(yaw + beta) * dt
    yaw = yaw + speed * np.sin(beta) / (wheelbase / 2) * dt
    return x, y, yaw


def footprint(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, length: float, width: float) -> np.ndarray:
    """(N, 4, 2) corners of the cars' rectangles [m]."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    lx = np.array([1, 1, -1, -1]) * length / 2
    ly = np.array([1, -1, -1, 1]) * width / 2
    return np.stack([x[:, None] + c * lx - s * ly, y[:, None] + s * lx + c * ly], -1)
