"""Pictures for people: a top-down map of a town with its road graph, and contact sheets."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from nerfgym.render.reference import ReferenceRenderer
from nerfgym.town.roads import is_road_segment, lane_indices

ToPixels = Callable[[np.ndarray], np.ndarray]  # world xy (M, 2) [m] -> image pixels (M, 2)


def top_down(renderer: ReferenceRenderer, pixels_per_m: float = 60.0) -> tuple[np.ndarray, ToPixels]:
    """Orthographic view of the town from above, (H, W, 3) uint8, north up.

    Also returns ``to_px(xy (M, 2)) -> (M, 2)`` mapping world metres to image pixels.
    """
    xmin, ymin, xmax, ymax = renderer.town.bounds
    w, h = int((xmax - xmin) * pixels_per_m), int((ymax - ymin) * pixels_per_m)
    px = 1.0 / pixels_per_m
    xs = xmin + (np.arange(w) + 0.5) * px
    ys = ymax - (np.arange(h) + 0.5) * px
    gx, gy = np.meshgrid(xs, ys)
    origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 10.0)], axis=1)
    dirs = np.broadcast_to(np.array([0.0, 0.0, -1.0]), origins.shape)
    rgb, _, _ = renderer.render_rays(origins, dirs, 0.0, px)

    def to_px(xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([(xy[:, 0] - xmin) * pixels_per_m, (ymax - xy[:, 1]) * pixels_per_m], axis=1)

    return rgb.reshape(h, w, 3), to_px


def road_map(renderer: ReferenceRenderer, pixels_per_m: float = 60.0) -> np.ndarray:
    """The top-down view with every lane's centre line drawn, arrows showing the driving direction."""
    import cv2

    img, to_px = top_down(renderer, pixels_per_m)
    img = np.ascontiguousarray(img[..., ::-1])  # cv2 draws in BGR
    net = renderer.town.road
    for idx in lane_indices(net):
        lane = net.get_lane(idx)
        s = np.linspace(0, lane.length, max(2, int(lane.length * 20)))
        pts = to_px(np.array([lane.position(v, 0.0) for v in s])).round().astype(np.int32)
        colour = (255, 120, 0) if is_road_segment(idx) else (0, 190, 255)
        cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        if is_road_segment(idx):
            a, b = to_px(np.array([lane.position(lane.length * 0.45, 0), lane.position(lane.length * 0.6, 0)]))
            cv2.arrowedLine(img, tuple(int(v) for v in a), tuple(int(v) for v in b), colour, 2, cv2.LINE_AA,
                            tipLength=0.5)
    return np.ascontiguousarray(img[..., ::-1])


def contact_sheet(images: list[np.ndarray], columns: int, width: int = 192) -> np.ndarray:
    """Thumbnails (each resized to ``width`` px wide) in a grid with 2 px white gutters, uint8 RGB."""
    import cv2

    thumbs = [cv2.resize(im, (width, int(round(im.shape[0] * width / im.shape[1]))), interpolation=cv2.INTER_AREA)
              for im in images]
    th = max(t.shape[0] for t in thumbs)
    rows = (len(thumbs) + columns - 1) // columns
    sheet = np.full((rows * (th + 2) + 2, columns * (width + 2) + 2, 3), 255, dtype=np.uint8)
    for k, t in enumerate(thumbs):
        r, c = divmod(k, columns)
        sheet[2 + r * (th + 2):2 + r * (th + 2) + t.shape[0], 2 + c * (width + 2):2 + c * (width + 2) + width] = t
    return sheet
