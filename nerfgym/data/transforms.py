"""Load a `transforms.json` dataset, in the instant-ngp or the nerfstudio form, into one structure.

Both forms store camera-to-world poses in the OpenGL convention that nerfgym uses (see
:mod:`nerfgym.cameras`), so poses are taken as written. Accepted fields:

* intrinsics, top level or per frame (per frame wins): ``fl_x``, ``fl_y``, ``cx``, ``cy``, ``w``,
  ``h``, or instant-ngp's ``camera_angle_x`` / ``camera_angle_y`` [rad]; missing ``w``/``h`` are read
  off the image, missing ``cx``/``cy`` default to the image centre;
* distortion ``k1 k2 k3 k4 p1 p2`` must be zero (undistort images first);
* depth: nerfstudio's ``depth_file_path`` (16-bit millimetres by default, scaled by a top-level
  ``depth_unit_scale_factor`` if present) or instant-ngp's ``depth_path`` (scaled by
  ``integer_depth_scale``); 0 means unknown and loads as NaN;
* ``applied_transform`` (nerfstudio) is kept for the caller; poses are not changed by it;
* ``true_transform_matrix`` (nerfgym, with pose noise) loads as :attr:`Dataset.true_c2w`, and
  ``semantics_file_path`` (nerfgym) as :attr:`Dataset.semantics`;
* under the top-level ``nerfgym`` key (:attr:`Dataset.metadata`): ``scene_box`` [[xmin, ymin, zmin], [xmax, ymax,
  zmax]] in metres, the box the field is fitted in (required by the fit), and ``pose_noise`` (true: the poses are
  GPS-grade, and the fit refines them by default).

Every problem raises :class:`~nerfgym.errors.DatasetError` naming the file, the frame and the field.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from nerfgym.cameras import Camera
from nerfgym.errors import DatasetError
from nerfgym.io import read_png

DISTORTION = ("k1", "k2", "k3", "k4", "p1", "p2")
PINHOLE_MODELS = ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE")


@dataclass
class Dataset:
    """Images with per-frame intrinsics and poses (world frame, OpenGL camera convention)."""

    path: Path  # the transforms.json
    images: np.ndarray  # (N, H, W, 3) uint8 RGB
    K: np.ndarray  # (N, 3, 3) float64
    c2w: np.ndarray  # (N, 4, 4) float64
    depth: np.ndarray | None = None  # (N, H, W) float32 [m] along the camera axis, NaN = unknown
    true_c2w: np.ndarray | None = None  # (N, 4, 4) float64 noise-free poses, if the capture kept them
    semantics: np.ndarray | None = None  # (N, H, W) uint8 Label values (nerfgym's reference captures)
    applied_transform: np.ndarray | None = None  # (4, 4) nerfstudio's record of a transform already applied
    file_paths: list[str] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)  # the file's "nerfgym" block, if any

    def __len__(self) -> int:
        return len(self.images)

    def subset(self, idx: np.ndarray) -> Dataset:
        """The frames ``idx`` (indices into this dataset), in that order, with everything else kept."""
        def take(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[idx]

        return replace(self, images=self.images[idx], K=self.K[idx], c2w=self.c2w[idx], depth=take(self.depth),
                       true_c2w=take(self.true_c2w), semantics=take(self.semantics),
                       file_paths=[self.file_paths[i] for i in idx] if self.file_paths else [])

    def camera(self, i: int) -> Camera:
        """Frame ``i``'s intrinsics as a :class:`Camera`."""
        k = self.K[i]
        return Camera(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]),
                      self.images.shape[2], self.images.shape[1])


class _Frame:
    """Field lookups for one frame, falling back to the file's top level; errors name the frame."""

    def __init__(self, path: Path, index: int, frame: dict, top: dict) -> None:
        self.path, self.index, self.frame, self.top = path, index, frame, top

    def error(self, key: str, msg: str) -> DatasetError:
        return DatasetError(f"{self.path}: frame {self.index} field '{key}': {msg}")

    def get(self, key: str) -> Any:
        return self.frame[key] if key in self.frame else self.top.get(key)

    def number(self, key: str, *, positive: bool = False, integer: bool = False) -> float | None:
        v = self.get(key)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.error(key, f"expected a finite number, got {v!r}")
        if integer and (v != int(v)):
            raise self.error(key, f"expected an integer, got {v!r}")
        if positive and v <= 0:
            raise self.error(key, f"expected a positive number, got {v!r}")
        return int(v) if integer else float(v)

    def matrix(self, key: str, required: bool) -> np.ndarray | None:
        v = self.frame.get(key)
        if v is None:
            if required:
                raise self.error(key, "missing (expected a 4x4 list of numbers)")
            return None
        try:
            if not isinstance(v, list) or any(
                    not isinstance(x, (int, float)) or isinstance(x, bool) for row in v for x in row):
                raise TypeError
            m = np.array(v, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise self.error(key, "expected a 4x4 (or 3x4) list of numbers") from None
        if m.shape == (3, 4):
            m = np.vstack([m, [0, 0, 0, 1]])
        if m.shape != (4, 4):
            raise self.error(key, f"expected a 4x4 matrix, got shape {m.shape}")
        if not np.isfinite(m).all():
            raise self.error(key, "contains NaN or infinity")
        if not np.allclose(m[3], [0, 0, 0, 1], atol=1e-6):
            raise self.error(key, f"last row must be [0, 0, 0, 1], got {m[3].tolist()}")
        r = m[:3, :3]
        if np.abs(r).max() > 1 + 1e-3 or not np.allclose(r.T @ r, np.eye(3), atol=1e-3) or np.linalg.det(r) < 0:
            raise self.error(key, "the rotation part is not a rotation (poses must be rigid, unscaled)")
        return m

    def file(self, key: str, base: Path, required: bool) -> Path | None:
        v = self.frame.get(key)
        if v is None:
            if required:
                raise self.error(key, "missing (expected a path to an image, relative to transforms.json)")
            return None
        if not isinstance(v, str) or not v:
            raise self.error(key, f"expected a path string, got {v!r}")
        p = base / v
        try:
            if not p.is_file() and not p.suffix:
                p = next((p.with_suffix(s) for s in (".png", ".jpg", ".jpeg") if p.with_suffix(s).is_file()), p)
            found = p.is_file()
        except (OSError, ValueError):
            raise self.error(key, f"unusable path {v!r}") from None
        if not found:
            raise self.error(key, f"file not found: {p}")
        return p

    def image(self, key: str, p: Path) -> np.ndarray:
        try:
            img = read_png(p)
        except (OSError, ValueError):
            img = None
        if img is None:
            raise self.error(key, f"cannot decode image {p}")
        return img


def _load_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"{path}: file not found (expected a transforms.json)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise DatasetError(f"{path}: not readable as JSON ({type(e).__name__}: {e})") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: top level must be an object with 'frames', got {type(data).__name__}")
    frames = data.get("frames")
    if not isinstance(frames, list) or not frames:
        raise DatasetError(f"{path}: field 'frames' must be a non-empty list")
    return data


def _intrinsics(f: _Frame, width: int, height: int) -> np.ndarray:
    model = f.get("camera_model")
    if model is not None and model not in PINHOLE_MODELS:
        raise f.error("camera_model", f"{model!r} is not supported; expected one of {PINHOLE_MODELS}")
    for k in DISTORTION:
        if f.number(k) not in (None, 0.0):
            raise f.error(k, "lens distortion is not supported; undistort the images and set it to 0")
    fx, fy = f.number("fl_x", positive=True), f.number("fl_y", positive=True)
    if fx is None:
        ax = f.number("camera_angle_x", positive=True)
        if ax is None:
            raise f.error("fl_x", "missing (give fl_x or camera_angle_x)")
        fx = 0.5 * width / math.tan(ax / 2)
    if fy is None:
        ay = f.number("camera_angle_y", positive=True)
        fy = 0.5 * height / math.tan(ay / 2) if ay is not None else fx
    cx, cy = f.number("cx"), f.number("cy")
    cx = width / 2 if cx is None else cx
    cy = height / 2 if cy is None else cy
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])


def load_transforms(path: str | os.PathLike) -> Dataset:
    """Read ``path`` (a transforms.json, or a folder holding one) into a :class:`Dataset`."""
    path = Path(path)
    if path.is_dir():
        path = path / "transforms.json"
    data = _load_json(path)
    base = path.parent
    images: list[np.ndarray] = []
    Ks, poses, names = [], [], []
    true_poses: list[np.ndarray | None] = []
    depths: list[np.ndarray | None] = []
    semantics: list[np.ndarray | None] = []
    for i, raw in enumerate(data["frames"]):
        if not isinstance(raw, dict):
            raise DatasetError(f"{path}: frame {i} must be an object, got {type(raw).__name__}")
        f = _Frame(path, i, raw, data)
        pose = f.matrix("transform_matrix", required=True)
        assert pose is not None  # required=True raises instead of returning None
        poses.append(pose)
        true_poses.append(f.matrix("true_transform_matrix", required=False))
        img_path = f.file("file_path", base, required=True)
        assert img_path is not None  # as above
        img = f.image("file_path", img_path)
        if img.ndim != 3:
            raise f.error("file_path", f"expected an RGB image, got shape {img.shape}")
        h, w = img.shape[:2]
        ww, hh = f.number("w", positive=True, integer=True), f.number("h", positive=True, integer=True)
        if (ww is not None and ww != w) or (hh is not None and hh != h):
            raise f.error("w", f"w x h = {ww} x {hh} but the image {img_path.name} is {w} x {h}")
        if images and img.shape != images[0].shape:
            raise f.error("file_path", f"image is {w} x {h}, frame 0's is {images[0].shape[1]} x {images[0].shape[0]}")
        images.append(img)
        Ks.append(_intrinsics(f, w, h))
        names.append(str(raw["file_path"]))
        depths.append(_depth(f, base, (h, w)))
        semantics.append(_semantics(f, base, (h, w)))
    applied = None
    if "applied_transform" in data:
        applied = _Frame(path, -1, {"applied_transform": data["applied_transform"]}, {}).matrix(
            "applied_transform", required=True)
    has_true = [p is not None for p in true_poses]
    if any(has_true) and not all(has_true):
        raise DatasetError(f"{path}: field 'true_transform_matrix' is on some frames only (frame "
                           f"{has_true.index(False)} lacks it)")
    depth = None
    if any(d is not None for d in depths):
        depth = np.stack([d if d is not None else np.full(images[0].shape[:2], np.nan, np.float32) for d in depths])
    meta = data["nerfgym"] if isinstance(data.get("nerfgym"), dict) else {}
    true_c2w = np.stack([p for p in true_poses if p is not None]) if all(has_true) else None
    sem = np.stack([s for s in semantics if s is not None]) if all(s is not None for s in semantics) else None
    return Dataset(path, np.stack(images), np.stack(Ks), np.stack(poses), depth, true_c2w, sem, applied, names, meta)


def _semantics(f: _Frame, base: Path, shape: tuple[int, int]) -> np.ndarray | None:
    p = f.file("semantics_file_path", base, required=False)
    if p is None:
        return None
    s = f.image("semantics_file_path", p)
    if s.shape != shape or s.dtype != np.uint8:
        raise f.error("semantics_file_path", f"expected a {shape[1]} x {shape[0]} uint8 label image, "
                      f"got {s.shape} {s.dtype}")
    return s


def _depth(f: _Frame, base: Path, shape: tuple[int, int]) -> np.ndarray | None:
    key, scale_key, default = ("depth_file_path", "depth_unit_scale_factor", 1e-3)
    if "depth_file_path" not in f.frame and "depth_path" in f.frame:
        key, scale_key, default = ("depth_path", "integer_depth_scale", 1e-3)
    p = f.file(key, base, required=False)
    if p is None:
        return None
    scale = f.number(scale_key, positive=True) or default
    d = f.image(key, p)
    if d.ndim != 2:
        raise f.error(key, f"expected a single-channel depth image, got shape {d.shape}")
    if d.shape != shape:
        raise f.error(key, f"depth is {d.shape[1]} x {d.shape[0]} but the image is {shape[1]} x {shape[0]}")
    out = d.astype(np.float32) * np.float32(scale)
    out[d == 0] = np.nan
    return out
