"""Boxes drawn into finished renders: ray-traced against each pixel's depth, so that what the scene hit first hides
them (the env's other cars, on top of any renderer's picture).

Reads an image batch, its depth and cameras, and boxes standing on their own yaw; writes into the images and the
depth, in place. Shading is flat per face: the top in full light, the ends and the sides darker.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from nerfgym.cameras import Camera
from nerfgym.grid import box_interval

SHADE = np.array([0.8, 0.62, 1.0])  # faces across the box's x (ends), y (sides) and z (top)


def draw_boxes(rgb: np.ndarray, depth: np.ndarray, c2w: np.ndarray, camera: Camera, boxes: np.ndarray,
               colours: np.ndarray) -> None:
    """Draw ``boxes`` (N, B, 7) [x, y, z (centre), yaw, half length, half width, half height] [m, rad] with
    ``colours`` (N, B, 3) uint8 into renders ``rgb`` (N, H, W, 3) uint8 and ``depth`` (N, H, W) [m, along the
    viewing axis] seen by cameras ``c2w`` (N, 4, 4), in place. Boxes of zero half length are skipped."""
    _draw(rgb, depth, np.ascontiguousarray(c2w, np.float64), camera.fx, camera.fy, camera.cx, camera.cy,
          np.ascontiguousarray(boxes, np.float64), colours, SHADE)


@njit(cache=True)
def _draw(rgb, depth, c2w, fx, fy, cx, cy, boxes, colours, shade):
    n, h, w = depth.shape
    for k in range(n):
        r, o = c2w[k, :3, :3], c2w[k, :3, 3]
        for b in range(boxes.shape[1]):
            bx, by, bz, yaw, hl, hw, hh = boxes[k, b]
            if hl <= 0.0:
                continue
            c, s = math.cos(yaw), math.sin(yaw)
            u0, u1, v0, v1, behind = w, -1, h, -1, 0
            for q in range(8):  # the box's extent on the image (the whole image if a corner is behind the camera)
                lx, ly, lz = hl * (1 - 2 * (q & 1)), hw * (1 - (q & 2)), hh * (1 - (q & 4) // 2)
                px, py, pz = bx + c * lx - s * ly - o[0], by + s * lx + c * ly - o[1], bz + lz - o[2]
                z = -(r[0, 2] * px + r[1, 2] * py + r[2, 2] * pz)
                if z <= 1e-6:
                    behind += 1
                    continue
                pu = fx * (r[0, 0] * px + r[1, 0] * py + r[2, 0] * pz) / z + cx
                pv = -fy * (r[0, 1] * px + r[1, 1] * py + r[2, 1] * pz) / z + cy
                u0, u1 = min(u0, int(math.floor(pu)) - 1), max(u1, int(math.ceil(pu)) + 1)
                v0, v1 = min(v0, int(math.floor(pv)) - 1), max(v1, int(math.ceil(pv)) + 1)
            if behind == 8:
                continue
            if behind:
                u0, u1, v0, v1 = 0, w - 1, 0, h - 1
            u0, u1, v0, v1 = max(u0, 0), min(u1, w - 1), max(v0, 0), min(v1, h - 1)
            # the ray's origin and the box's axes in the box's frame, where the box spans -half to half
            ox, oy, oz = o[0] - bx, o[1] - by, o[2] - bz
            ox, oy = c * ox + s * oy, -s * ox + c * oy
            hi = np.array([hl, hw, hh])
            lo = -hi
            for v in range(v0, v1 + 1):
                dv = -(v + 0.5 - cy) / fy
                for u in range(u0, u1 + 1):
                    du = (u + 0.5 - cx) / fx
                    dx = r[0, 0] * du + r[0, 1] * dv - r[0, 2]
                    dy = r[1, 0] * du + r[1, 1] * dv - r[1, 2]
                    dz = r[2, 0] * du + r[2, 1] * dv - r[2, 2]
                    dx, dy = c * dx + s * dy, -s * dx + c * dy
                    t0, t1 = box_interval(ox, oy, oz, dx, dy, dz, lo, hi)
                    if not (t1 > t0 > 0.0 and t0 < depth[k, v, u]):
                        continue
                    depth[k, v, u] = t0
                    # the face it enters: the axis on which the entry point lies at the box's extent
                    px, py, pz = abs(ox + t0 * dx) / hl, abs(oy + t0 * dy) / hw, abs(oz + t0 * dz) / hh
                    face = 0 if px >= py and px >= pz else (1 if py >= pz else 2)
                    for ch in range(3):
                        rgb[k, v, u, ch] = min(255, int(colours[k, b, ch] * shade[face] + 0.5))
