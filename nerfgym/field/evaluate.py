"""Evaluate a fitted field: held-out aerial views, and street views against the reference renderer.

Street-level figures use the car-camera captures (`ground/transforms.json`): their images and
depth come from the reference renderer and serve as ground truth only; the field never trained
on them. They are given per semantic class, and as a cross-domain retrieval error
(:mod:`nerfgym.field.street`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from nerfgym.cameras import Camera, camera_rays, project
from nerfgym.data.transforms import load_transforms
from nerfgym.field.backend import render_image
from nerfgym.field.metrics import psnr, ssim
from nerfgym.field.scene import split
from nerfgym.field.street import field_retrieval, street_metrics
from nerfgym.field.trainer import Trainer
from nerfgym.io import write_artifact, write_png
from nerfgym.scale import scaled

METRICS_FORMAT = "nerfgym.field_metrics"
METRICS_VERSION = 1
RETRIEVAL_SPACING = 0.1  # [m] at scale 1: between the lane poses that street views are retrieved among


def pose_errors(c2w: np.ndarray, true_c2w: np.ndarray) -> dict[str, float]:
    """Mean position error [m] and rotation error [deg] of poses (N, 4, 4) against the truth.

    Also after the rigid alignment (Kabsch on the camera centres) that best maps the poses onto
    the truth: a field and its poses can drift together, which no image can see.
    """
    def errors(poses: np.ndarray) -> tuple[float, float]:
        t = np.linalg.norm(poses[:, :3, 3] - true_c2w[:, :3, 3], axis=1)
        cos = (np.einsum("nij,nij->n", poses[:, :3, :3], true_c2w[:, :3, :3]) - 1) / 2
        return float(t.mean()), float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())

    a, b = c2w[:, :3, 3], true_c2w[:, :3, 3]
    u, _, vt = np.linalg.svd((a - a.mean(0)).T @ (b - b.mean(0)))
    rot = (u @ np.diag([1, 1, np.sign(np.linalg.det(u @ vt))]) @ vt).T
    aligned = c2w.copy()
    aligned[:, :3, :3] = rot @ c2w[:, :3, :3]
    aligned[:, :3, 3] = (a - a.mean(0)) @ rot.T + b.mean(0)
    raw, ali = errors(c2w), errors(aligned)
    return {"position_m": raw[0], "rotation_deg": raw[1], "aligned_position_m": ali[0], "aligned_rotation_deg": ali[1]}


def seen_by(points: np.ndarray, c2w: np.ndarray, camera: Camera) -> np.ndarray:
    """Whether each world point (..., 3) lies in front of and inside the image of at least one of the cameras
    c2w (N, 4, 4), occlusion aside: the pixels of a held-out view that some training view sees. A capture's
    outermost views see ground no other view does (a flight line's end): no field can know it, and
    ``psnr_seen`` leaves it out."""
    flat = points.reshape(-1, 3)
    seen = np.zeros(len(flat), bool)
    for pose in c2w:
        uv, depth = project(flat, pose, camera)
        seen |= (depth > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    return seen.reshape(points.shape[:-1])


def _side_by_side(rows: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """reference | field | 4 x absolute error, one row per view; float images in [0, 1] -> uint8."""
    out = [np.concatenate([ref, pred, np.clip(4 * np.abs(pred - ref), 0, 1)], axis=1) for ref, pred in rows]
    return (np.concatenate(out, axis=0) * 255 + 0.5).astype(np.uint8)


def evaluate(run: str | os.PathLike, ground: str | os.PathLike | None = None, n_street: int = 50,
             trainer: Trainer | None = None, other_aerial: str | os.PathLike | None = None) -> dict:
    """Compute every figure, write ``metrics.json`` and the side-by-side PNGs into the run folder.

    The held-out aerial views need the aerial images: without ``trainer``, the run's dataset is read
    again from where it was fitted (:meth:`Trainer.from_run`). ``other_aerial``: another aerial dataset of the
    same town (another flight plan's, say), whose held-out views are scored too (``aerial_other``), so
    that fields fitted to different flights compare on the same pictures.
    """
    run = Path(run)
    tr = trainer or Trainer.from_run(run)
    if tr.pose_refine:
        tr.align_holdout()
    poses, data = tr.current_poses(), tr.data
    aerial, rows = [], []
    for k, i in enumerate(data.held_idx):
        rgb, depth, _ = render_image(tr.field, poses[i], data.camera)
        origins, dirs = camera_rays(poses[i][None], data.camera)
        seen = seen_by((origins + depth[None, ..., None] * dirs)[0], poses[data.train_idx], data.camera)
        image = data.images[i]
        aerial.append((psnr(rgb, image), ssim(rgb, image), psnr(rgb, image, seen), seen.mean()))
        if k < 3:
            rows.append((image, rgb))
    write_png(run / "aerial_side_by_side.png", _side_by_side(rows))
    metrics: dict = {"aerial_holdout": {"views": len(aerial), "psnr": float(np.mean([a[0] for a in aerial])),
                                        "ssim": float(np.mean([a[1] for a in aerial])),
                                        "psnr_seen": _mean_seen([a[2] for a in aerial]),
                                        "seen_share": float(np.mean([a[3] for a in aerial]))},
                     "scale": tr.scale, "steps": tr.step, "seconds": tr.elapsed,
                     "stopped_by_clock": tr.stopped_by_clock}
    if other_aerial is not None:
        other, scores = load_transforms(other_aerial), []
        for i in split(len(other), tr.config.holdout_every)[1]:
            rgb = render_image(tr.field, other.c2w[i], other.camera(i))[0]
            image = other.images[i].astype(np.float64) / 255
            scores.append((psnr(rgb, image), ssim(rgb, image)))
        metrics["aerial_other"] = {"dataset": str(other.path), "views": len(scores),
                                   "psnr": float(np.mean([a[0] for a in scores])),
                                   "ssim": float(np.mean([a[1] for a in scores]))}
    if data.ds.true_c2w is not None:
        idx = data.train_idx
        metrics["poses"] = {"before": pose_errors(data.ds.c2w[idx], data.ds.true_c2w[idx]),
                            "after": pose_errors(poses[idx], data.ds.true_c2w[idx])}

    ground_path = Path(ground) if ground else data.ds.path.parent.parent / "ground"  # beside aerial/
    if (ground_path / "transforms.json").exists() or ground_path.suffix == ".json":
        metrics["street"] = _street(tr, ground_path, n_street, run)
    write_artifact(run / "metrics.json", METRICS_FORMAT, METRICS_VERSION, tr.config.to_dict(),
                   {"dataset": str(tr.dataset_path), "metrics": metrics})
    if tr.history:
        plot_history(tr.history, run / "psnr_curve.png")
    return metrics


def plot_history(history: list[dict], path: Path) -> None:
    """Held-out aerial PSNR against wall time, as a PNG."""
    from nerfgym.plots import pyplot, save_figure

    fig, ax = pyplot().subplots(figsize=(5, 3.2), dpi=120)
    ax.plot([h["seconds"] / 60 for h in history], [h["holdout_psnr"] for h in history], marker="o", ms=3)
    ax.axhline(28, color="grey", ls="--", lw=0.8)
    ax.set_xlabel("wall time [min]")
    ax.set_ylabel("held-out aerial PSNR [dB]")
    ax.grid(alpha=0.3)
    save_figure(fig, path)


def _street(tr: Trainer, ground_path: Path, n: int, run: Path) -> dict:
    """The street figures (:mod:`nerfgym.field.street`) at ``n`` ground views, and retrieval on the road graph."""
    from nerfgym.town.roads import load_road_network

    gds = load_transforms(ground_path)
    out, rows = street_metrics(tr.field, gds, n)
    write_png(run / "street_side_by_side.png", _side_by_side(rows))
    if tr.roads_path.exists():
        out["retrieval"] = field_retrieval(tr.field, gds, load_road_network(tr.roads_path),
                                           spacing=scaled(RETRIEVAL_SPACING, tr.scale))
    out["dataset"] = str(ground_path)
    return out


def _mean_seen(values: list[float]) -> float:
    """The mean of the views' PSNR over pixels a training view saw, of the views with any (NaN: none had)."""
    seen = [v for v in values if not np.isnan(v)]
    return float(np.mean(seen)) if seen else float("nan")
