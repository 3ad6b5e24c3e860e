"""The car: highway-env's kinematic bicycle model at 1/10 scale, stepped for many cars at once."""

from __future__ import annotations

import functools

import numpy as np


def slip_angle(steering: np.ndarray) -> np.ndarray:
    """The angle [rad] between the direction of travel at mid-wheelbase and the body's yaw."""
    return np.arctan(0.5 * np.tan(steering))


def slip_from_yaw_rate(rate, speed, wheelbase: float):
    """The slip angle [rad] at mid-wheelbase that a yaw rate [rad/s] at a speed [m/s] implies: :func:`bicycle_step`'s
    yaw rate, ``speed sin(beta) / (wheelbase / 2)``, solved for beta (clipped to +-90 deg; 0 at standstill)."""
    rate, speed = np.asarray(rate, np.float64), np.asarray(speed, np.float64)
    ratio = np.divide(rate * (wheelbase / 2), speed, out=np.zeros(np.broadcast(rate, speed).shape), where=speed != 0)
    return np.arcsin(np.clip(ratio, -1.0, 1.0))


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


# a car as two boxes, in car lengths: (centre ahead of the car's reference point, half length, half width in car
# widths, bottom, height), and the cabin's glass colour
BODY, CABIN, GLASS = (0.0, 0.5, 0.5, 0.0, 0.2), (-0.06, 0.28, 0.45, 0.2, 0.13), np.array([45, 55, 68], np.uint8)


@functools.lru_cache(maxsize=8)
def _car_shape(length: float, width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The body's and the cabin's centres ahead (2,) and up (2,), and their half extents (2, 3) [m]."""
    ahead = np.array([BODY[0], CABIN[0]]) * length
    z = np.array([BODY[3] + BODY[4] / 2, CABIN[3] + CABIN[4] / 2]) * length
    half = np.array([[p[1] * length, p[2] * width, p[4] / 2 * length] for p in (BODY, CABIN)])
    return ahead, z, half


def car_boxes(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, present: np.ndarray, length: float,
              width: float) -> np.ndarray:
    """Cars at x, y [m], yaw [rad] (E, N), those ``present``, as boxes (E, 2N, 7) [x, y, z, yaw, half extents]: a
    body, then a cabin; absent cars' boxes are empty."""
    ahead, z, half = _car_shape(length, width)
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    boxes = np.empty((*x.shape, 2, 7))
    boxes[..., 0], boxes[..., 1] = x[..., None] + ahead * c, y[..., None] + ahead * s
    boxes[..., 2], boxes[..., 3] = z, yaw[..., None]
    boxes[..., 4:] = half * present[..., None, None]
    return boxes.reshape(len(x), -1, 7)


def box_colours(colour: np.ndarray) -> np.ndarray:
    """The colours (E, 2N, 3) of :func:`car_boxes`' boxes for car bodies of ``colour`` (E, N, 3): cabins of glass."""
    return np.stack([colour, np.broadcast_to(GLASS, colour.shape)], -2).reshape(len(colour), -1, 3)
