"""``render_mode="rgb_array"``: a top-down map of the town with the route, the car and its camera view."""

from __future__ import annotations

import numpy as np

MAP_SIZE = 512  # [px] square; a multiple of 16, as video encoders want
INSET = 3  # camera view magnification


def _base(fleet) -> tuple[np.ndarray, float]:
    """The map without the car (cached on the fleet) and its scale [px/m]."""
    cached = getattr(fleet, "_map", None)
    if cached is not None:
        return cached
    import cv2

    scene = fleet.scene
    xmin, ymin, xmax, ymax = scene.bounds
    scale = MAP_SIZE / max(xmax - xmin, ymax - ymin)
    road = cv2.resize(scene.drivable.astype(np.uint8), (round((xmax - xmin) * scale), round((ymax - ymin) * scale)),
                      interpolation=cv2.INTER_AREA)[::-1]  # north up
    img = np.zeros((MAP_SIZE, MAP_SIZE, 3), np.uint8)
    img[:] = (77, 128, 54)
    img[: road.shape[0], : road.shape[1]][road > 0] = (80, 80, 84)
    for x0, y0, x1, y1 in scene.houses:
        p0, p1 = _px(np.array([[x0, y1], [x1, y0]]), scene.bounds, scale)
        cv2.rectangle(img, tuple(p0), tuple(p1), (150, 95, 70), -1)
    cv2.polylines(img, [_px(fleet.route.xy, scene.bounds, scale)], False, (255, 200, 0), 2, cv2.LINE_AA)
    fleet._map = (img, scale)
    return fleet._map


def _px(xy: np.ndarray, bounds: tuple[float, float, float, float], scale: float) -> np.ndarray:
    return np.stack([(xy[:, 0] - bounds[0]) * scale, (bounds[3] - xy[:, 1]) * scale], -1).round().astype(np.int32)


def map_frame(fleet, i: int, view: np.ndarray) -> np.ndarray:
    """(512, 512, 3) uint8: car i on the map, its camera view ``view`` (H, W, 3) inset at the top right."""
    import cv2

    from nerfgym.envs.car import footprint

    base, scale = _base(fleet)
    img = base.copy()
    c = fleet.config
    body = footprint(fleet.x[i:i + 1], fleet.y[i:i + 1], fleet.yaw[i:i + 1], c.car_length, c.car_width)[0]
    cv2.fillPoly(img, [_px(body, fleet.scene.bounds, scale)], (230, 30, 30), cv2.LINE_AA)
    tip = [fleet.x[i] + c.car_length * np.cos(fleet.yaw[i]), fleet.y[i] + c.car_length * np.sin(fleet.yaw[i])]
    nose = _px(np.array([[fleet.x[i], fleet.y[i]], tip]), fleet.scene.bounds, scale)
    cv2.line(img, tuple(nose[0]), tuple(nose[1]), (255, 255, 255), 2, cv2.LINE_AA)
    inset = np.repeat(np.repeat(view, INSET, 0), INSET, 1)[: MAP_SIZE // 2, : MAP_SIZE // 2]
    h, w = inset.shape[:2]
    img[4:4 + h, MAP_SIZE - 4 - w:MAP_SIZE - 4] = inset
    return img
