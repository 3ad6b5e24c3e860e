"""Street views judged against the reference town: per semantic class, and by cross-domain retrieval.

The ground capture's images, depth and semantic masks come from the reference renderer and serve as
ground truth only; the field never trained on them.

* **Per class** (:data:`nerfgym.town.config.CLASSES`: sky, road, sidewalk, vegetation, house, pole):
  PSNR and SSIM over the class's pixels pooled across the views, the depth error where the reference
  has depth, and the field's opacity there (on the sky, any opacity is haze).
* **Retrieval**: does a field view look like the town where it was taken? Each reference view looks
  up its nearest neighbour among field renders on a dense grid of lane poses (every lane's centre
  line, ``spacing`` apart, heading along the lane), compared by normalised low-resolution pixels
  (:func:`descriptors`); the error is the distance between the two cameras.
"""

from __future__ import annotations

import numpy as np

from nerfgym.cameras import CarCamera
from nerfgym.field.backend import render_views
from nerfgym.field.metrics import psnr, ssim_map
from nerfgym.town.config import CLASSES

DESCRIPTOR = (16, 12)  # (width, height) [px] of a retrieval descriptor


def spread(count: int, n: int) -> np.ndarray:
    """Indices of ``n`` (at most ``count``) views spread evenly over a capture of ``count``, first and last
    included."""
    return np.linspace(0, count - 1, min(n, count)).round().astype(int)


def class_metrics(rgb: np.ndarray, depth: np.ndarray, opacity: np.ndarray, ref: np.ndarray,
                  ref_depth: np.ndarray | None, labels: np.ndarray,
                  smap: np.ndarray | None = None) -> dict[str, dict[str, float]]:
    """Per class of :data:`CLASSES`, over the pixels of views (N, H, W): ``share`` of the pixels, ``psnr`` and
    ``ssim`` pooled over them, ``opacity`` (the field's mean) and, where the reference has depth,
    ``depth_mae`` [m]. rgb and ref (N, H, W, 3) in [0, 1]; depths (N, H, W) [m], inf where none; ``smap``
    (N, H, W) the views' :func:`ssim_map` if the caller has it already."""
    if smap is None:
        smap = np.stack([ssim_map(a, b) for a, b in zip(rgb, ref, strict=True)])
    out: dict[str, dict[str, float]] = {}
    for name, group in CLASSES.items():
        mask = np.isin(labels, group)
        if not mask.any():
            continue
        row = {"share": float(mask.mean()), "psnr": psnr(rgb, ref, mask), "ssim": float(smap[mask].mean()),
               "opacity": float(opacity[mask].mean())}
        valid = mask & np.isfinite(ref_depth) if ref_depth is not None else None
        if valid is not None and valid.any():
            row["depth_mae"] = float(np.abs(depth - ref_depth)[valid].mean())
        out[name] = row
    return out


def street_metrics(field, gds, n: int = 50) -> tuple[dict, list[tuple[np.ndarray, np.ndarray]]]:
    """Every street figure of ``field`` at ``n`` views of the ground capture ``gds`` (a Dataset): the
    per-view means ``psnr`` (each view's in ``view_psnr``), ``ssim``, ``depth_mae``, ``road_psnr``,
    ``road_depth_mae``, the per-class table
    ``classes`` (:func:`class_metrics`), and the first four (reference, field) image pairs."""
    cam = gds.camera(0)
    pick = spread(len(gds), n)
    rgb, depth, acc = render_views(field, gds.c2w[pick], cam)
    ref = gds.images[pick].astype(np.float64) / 255
    smap = np.stack([ssim_map(a, b) for a, b in zip(rgb, ref, strict=True)])  # per view: ssim() is its mean
    per_view = [float(psnr(a, b)) for a, b in zip(rgb, ref, strict=True)]
    out: dict = {"psnr": float(np.mean(per_view)), "view_psnr": per_view,
                 "ssim": float(np.mean(smap.mean(axis=(1, 2))))}
    if gds.depth is not None:
        ref_depth = gds.depth[pick]
        valid = np.isfinite(ref_depth)
        out["depth_mae"] = float(np.mean([np.abs(d - r)[v].mean() for d, r, v in zip(depth, ref_depth, valid,
                                                                                    strict=True)]))
        if gds.semantics is not None:
            road = np.isin(gds.semantics[pick], CLASSES["road"]) & valid
            views = [k for k in range(len(pick)) if road[k].any()]
            if views:
                out["road_psnr"] = float(np.mean([psnr(rgb[k], ref[k], road[k]) for k in views]))
                out["road_depth_mae"] = float(np.mean([np.abs(depth[k] - ref_depth[k])[road[k]].mean()
                                                       for k in views]))
    if gds.semantics is not None:
        out["classes"] = class_metrics(rgb, depth, acc, ref, None if gds.depth is None else gds.depth[pick],
                                       gds.semantics[pick], smap)
    out["views"] = len(pick)
    return out, [(ref[k], rgb[k]) for k in range(min(4, len(pick)))]


def lane_grid(road, spacing: float = 0.1) -> np.ndarray:
    """(M, 3) car poses [x, y, yaw] along every lane's centre line, ``spacing`` [m] apart, heading along it."""
    from nerfgym.town.roads import lane_indices

    poses = []
    for index in lane_indices(road):
        lane = road.get_lane(index)
        for s in np.arange(0.5 * spacing, lane.length, spacing):
            x, y = lane.position(s, 0.0)
            poses.append((x, y, lane.heading_at(s)))
    return np.array(poses)


def descriptors(images: np.ndarray, size: tuple[int, int] = DESCRIPTOR) -> np.ndarray:
    """(N, D) float32 descriptors of images (N, H, W, 3) (uint8, or float in [0, 1]): the image shrunk to ``size``
    (width, height) by area averaging, less its mean, over its norm (a dot product of two is their
    normalised cross-correlation)."""
    import cv2

    small = np.stack([cv2.resize(np.asarray(im, np.float32), size, interpolation=cv2.INTER_AREA)
                      for im in images]).reshape(len(images), -1)
    small -= small.mean(1, keepdims=True)
    return small / np.maximum(np.linalg.norm(small, axis=1, keepdims=True), 1e-9)


def retrieval_error(queries: np.ndarray, query_xy: np.ndarray, database: np.ndarray,
                    database_xy: np.ndarray) -> dict[str, float]:
    """Position error [m] of the nearest database image for each query, by :func:`descriptors`.

    queries (N, H, W, 3) and database (M, h, w, 3) images; query_xy (N, 2) and database_xy (M, 2) their
    cameras' positions [m]. Returns the median, mean and 90th percentile error and the share of queries
    within 0.5 m."""
    nearest = np.argmax(descriptors(queries) @ descriptors(database).T, axis=1)
    err = np.linalg.norm(database_xy[nearest] - query_xy, axis=1)
    return {"median_m": float(np.median(err)), "mean_m": float(err.mean()), "p90_m": float(np.percentile(err, 90)),
            "within_0.5m": float((err <= 0.5).mean()), "queries": len(queries), "database": len(database)}


def field_retrieval(field, gds, road, spacing: float = 0.1, n: int = 200) -> dict[str, float]:
    """:func:`retrieval_error` of ``n`` views of the ground capture ``gds`` against renders of ``field`` on the
    :func:`lane_grid` of ``road``, from car cameras at the capture's height and pitch."""
    pick = spread(len(gds), n)
    c2w = gds.c2w[pick]
    forward = -c2w[:, :3, 2]
    camera = CarCamera(height=float(np.median(c2w[:, 2, 3])),
                       pitch=float(np.degrees(np.median(np.arcsin(np.clip(forward[:, 2], -1, 1))))))
    grid = lane_grid(road, spacing)
    db_c2w = camera.c2w(grid[:, 0], grid[:, 1], grid[:, 2])
    small = gds.camera(0).scaled(2 * DESCRIPTOR[0] / gds.images.shape[2])
    rgb = render_views(field, db_c2w, small)[0]
    return retrieval_error(gds.images[pick], c2w[:, :2, 3], rgb, db_c2w[:, :2, 3])
