"""Camera poses from images: structure from motion with pycolmap, placed in nerfgym's world frame
(``nerfgym poses``).

Reads a folder of images from one camera and where they were taken (:mod:`.gps`: a CSV, or the images' own EXIF
GPS). Writes OUT/transforms.json with the registered images under OUT/images, undistorted and at 1/``downscale``
of their size (the size the fit trains at), and COLMAP's own model under OUT/colmap.

1. pycolmap's SIFT features (on the images shrunk to ``sfm_size``), matching (each image with its nearest by
   GPS, or exhaustive) and incremental mapping give the poses up to a similarity, and the lens (``camera_model``:
   radial distortion by default).
2. :func:`~nerfgym.ingest.align.align` puts them in the world frame: by the GPS positions, or a known distance
   between two cameras, then the ground plane at z = 0.
3. Each image is undistorted with pycolmap into a pinhole camera, and the scene box is what the cameras see: the
   ground their images cover and up to above the highest reconstructed point.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nerfgym.cameras import OPENGL_FROM_OPENCV, Camera
from nerfgym.data.points import POINTS_FILE, write_points
from nerfgym.errors import ConfigError, DatasetError
from nerfgym.ingest.align import align, scene_box
from nerfgym.ingest.colmap import extract, import_pycolmap, reconstruct
from nerfgym.ingest.geo import LocalFrame
from nerfgym.ingest.gps import exif_gps, gps_pairs, has_exif_gps, read_gps, to_world
from nerfgym.io import atomic_write_json, read_png, write_png
from nerfgym.scale import FULL_SIZE, check_scale

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
POSES_FORMAT = "nerfgym.capture"  # the same dataset format as nerfgym town's captures (capture/writer.py)
POSES_FORMAT_VERSION = 1
CAMERA_MODELS = ("PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV")


@dataclass(frozen=True)
class PosesConfig:
    """How ``nerfgym poses`` reconstructs and places the cameras."""

    downscale: int = 1
    """The images are written at 1/downscale of their size, the size the fit trains at."""
    sfm_size: int = 1600
    """Longest image side [px] structure from motion finds its features at (pycolmap's max_image_size; 0: the
    images' own size). Halving it quarters the feature extraction's time and cuts the matching's."""
    camera_model: str = "SIMPLE_RADIAL"
    """pycolmap's lens model to estimate: PINHOLE (no distortion), SIMPLE_RADIAL (one radial term, a drone's
    camera), RADIAL (two) or OPENCV (two radial, two tangential). The images are undistorted with it."""
    scale: float = FULL_SIZE
    """The scene's scale (:mod:`nerfgym.scale`), written into the dataset for the fit's defaults: 10, full size, as
    a capture placed by GPS is in real metres. A road network beside the dataset gives it instead."""
    min_registered: float = 0.5
    """Smallest share of the images the reconstruction must register."""
    gps_tolerance: float = 0.5
    """Largest median horizontal distance between a GPS position and its aligned camera centre, over the GPS
    positions' horizontal spread (their RMS distance to their centroid): past it the GPS and the reconstruction
    disagree. Names matched to the wrong images give 0.8 or more; a camera's own GPS can be 0.32 (caliterra, 14 m
    off along its flight lines)."""
    max_features: int = 8192
    """SIFT features per image."""
    neighbours: int = 20
    """With GPS, each image is matched with the images of its this many nearest GPS positions (0: with every
    image, exhaustive matching, as without GPS). On 2 cores, matching is most of the time: 100 images at
    1024 x 768 take about 10 minutes exhaustively."""
    seed: int = 0
    """Seed of COLMAP's RANSAC and of the ground plane's."""

    def __post_init__(self) -> None:
        if (self.downscale < 1 or not 0 < self.min_registered <= 1 or self.gps_tolerance <= 0
                or self.max_features < 64 or self.neighbours < 0 or not (self.sfm_size == 0 or self.sfm_size >= 64)):
            raise ConfigError(f"PosesConfig: downscale >= 1, min_registered in (0, 1], gps_tolerance > 0, "
                              f"max_features >= 64, neighbours >= 0 and sfm_size 0 or >= 64 expected, got {self}")
        if self.camera_model not in CAMERA_MODELS:
            raise ConfigError(f"PosesConfig.camera_model: one of {', '.join(CAMERA_MODELS)} expected, got "
                              f"{self.camera_model!r}")
        check_scale(self.scale, "PosesConfig.scale")


@dataclass
class PosesReport:
    """What ``nerfgym poses`` did: counts, errors, the similarity it applied and its timings."""

    images: int
    registered: int
    reprojection_px: float
    points: int
    scale: float  # metres per reconstruction unit
    gps: str = ""  # where the positions came from: a CSV, the images' EXIF, or a known distance
    origin: dict | None = None  # the world frame's origin (LocalFrame.to_dict) when the positions were lat/lon
    lens: dict = field(default_factory=dict)  # pycolmap's camera model and its parameters, before undistortion
    gps_median_m: float | None = None  # median horizontal distance, GPS position to aligned camera centre
    ground_inliers: float = 0.0  # share of the points on the ground plane
    seconds: dict[str, float] = field(default_factory=dict)
    unregistered: list[str] = field(default_factory=list)

    def summary(self) -> str:
        gps = f", GPS median residual {self.gps_median_m:.3f} m horizontally" if self.gps_median_m is not None else ""
        return (f"registered {self.registered} of {self.images} images, mean reprojection error "
                f"{self.reprojection_px:.2f} px, {self.points} points, placed by {self.gps}{gps}, "
                f"{100 * self.ground_inliers:.0f}% of the points on the ground plane, lens {self.lens.get('model')} "
                f"({', '.join(f'{v:.4g}' for v in self.lens.get('params', []))})")


def list_images(folder: str | os.PathLike) -> list[Path]:
    """The images of a folder, sorted by name; refuses an empty folder and images of mixed sizes."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a folder (expected a folder of aerial images)")
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if len(paths) < 3:
        raise DatasetError(f"{folder}: found {len(paths)} images ({', '.join(IMAGE_SUFFIXES)}); structure from "
                           "motion needs at least 3")
    first = None
    for p in paths:
        img = read_png(p)
        if img is None or img.ndim != 3:
            raise DatasetError(f"{p}: cannot decode it as an RGB image")
        if first is None:
            first = (p, img.shape)
        elif img.shape != first[1]:
            raise DatasetError(f"{folder}: images of mixed sizes: {p.name} is {img.shape[1]} x {img.shape[0]}, "
                               f"{first[0].name} is {first[1][1]} x {first[1][0]}; one camera, one size expected")
    return paths


def estimate_poses(images: str | os.PathLike, out: str | os.PathLike, gps: str | os.PathLike | None = None,
                   origin: LocalFrame | None = None, known_distance: tuple[str, str, float] | None = None,
                   config: PosesConfig = PosesConfig()) -> PosesReport:
    """Reconstruct the cameras of ``images`` and write OUT/transforms.json in the world frame (module doc).
    Placed by ``gps`` (a CSV), else by ``known_distance``, else by the images' EXIF GPS; latitudes and longitudes
    around ``origin``, by default their centre (``PosesReport.origin``). pycolmap logs its progress to stderr."""
    images, out = Path(images), Path(out)
    paths = list_images(images)
    if not has_exif_gps(paths[0]) and gps is None and known_distance is None:
        raise ConfigError(f"{paths[0]}: no GPS in its EXIF, so the scale needs --gps FILE, or --known-distance "
                          "IMAGE_A IMAGE_B METRES")
    csv = read_gps(gps) if gps is not None else None
    out.mkdir(parents=True, exist_ok=True)
    work = out / ".colmap.tmp"  # becomes OUT/colmap once the poses are written; removed if anything fails
    try:
        seconds = {"features": extract(images, work, config)}
        if csv is not None:
            found, source = csv, str(gps)
        elif known_distance is None:
            found, source = (exif_gps(work / "database.db"), True), f"{images}'s EXIF GPS"
            if len(found[0]) < 3:
                raise ConfigError(f"{images}: {len(found[0])} of {len(paths)} images have GPS in their EXIF, at least "
                                  "3 needed; give --gps FILE, or --known-distance IMAGE_A IMAGE_B METRES")
        else:
            found, source = None, "a known distance"
        positions, frame = to_world(*found, origin, source) if found is not None else (None, None)
        report, placed = _estimate(images, paths, work, positions, source, known_distance, config)
        report.seconds = {**seconds, **report.seconds}
        report.origin = frame.to_dict() if frame is not None else None
        t0 = time.perf_counter()
        _write(out, images, placed, report, config)
        report.seconds["writing"] = time.perf_counter() - t0
        if (out / "colmap").exists():
            shutil.rmtree(out / "colmap")
        work.rename(out / "colmap")
    finally:
        if work.exists():
            shutil.rmtree(work)
    return report


def _estimate(images: Path, paths: list[Path], work: Path, positions: dict[str, np.ndarray] | None,
              source: str, known_distance: tuple[str, str, float] | None,
              config: PosesConfig) -> tuple[PosesReport, Placed]:
    """The reconstruction in ``work``, placed in the world frame, and its report."""
    names = [p.name for p in paths]
    pairs = gps_pairs(positions, names, config.neighbours) if positions is not None and config.neighbours > 0 else None
    model, times = reconstruct(images, work, config, pairs)
    reg = sorted(model.images.values(), key=lambda im: im.name) if model is not None else []
    registered = [im.name for im in reg]
    if len(reg) < config.min_registered * len(paths):
        raise DatasetError(f"{images}: structure from motion registered {len(reg)} of {len(paths)} images, fewer than "
                           f"{config.min_registered:.0%}: the images overlap too little or are too small (a real "
                           "drone's 1000 px or more work; overlap of 60% or more between neighbours)")
    assert model is not None
    # camera-to-world in the reconstruction's frame, OpenGL axes
    c2w = np.stack([np.linalg.inv(np.vstack([im.cam_from_world().matrix(), [0, 0, 0, 1]])) for im in reg])
    c2w[:, :3, :3] = c2w[:, :3, :3] @ OPENGL_FROM_OPENCV
    frame_of = {im.image_id: k for k, im in enumerate(reg)}
    points = np.array([p.xyz for p in model.points3D.values()])
    colours = np.array([p.color for p in model.points3D.values()], np.uint8)
    tracks = [np.array(sorted({frame_of[e.image_id] for e in p.track.elements}), np.int32)
              for p in model.points3D.values()]
    poses, pts, scale, gps_median, share = align(c2w, points, registered, positions, known_distance,
                                                 config.gps_tolerance, config.seed, source)
    cam = model.cameras[reg[0].camera_id]
    report = PosesReport(len(paths), len(reg), float(model.compute_mean_reprojection_error()), len(points), scale,
                         source, None, {"model": cam.model_name, "params": [float(v) for v in cam.params]},
                         gps_median, share, times, sorted(set(names) - set(registered)))
    return report, Placed(registered, poses, cam, pts, colours, tracks)


@dataclass(frozen=True)
class Placed:
    """A reconstruction in the world frame: its images' names, poses (N, 4, 4), pycolmap camera, points (M, 3),
    their colours (M, 3) uint8 and, for each, the indices into ``names`` of the images that saw it."""

    names: list[str]
    poses: np.ndarray
    camera: Any
    points: np.ndarray
    colours: np.ndarray
    tracks: list[np.ndarray]


def _write(out: Path, images: Path, placed: Placed, report: PosesReport, config: PosesConfig) -> None:
    """OUT/images, undistorted with pycolmap and at 1/downscale, and OUT/transforms.json."""
    import cv2

    pycolmap = import_pycolmap()
    f = config.downscale
    small = pycolmap.Camera(model=placed.camera.model_name, width=placed.camera.width,
                            height=placed.camera.height, params=placed.camera.params)
    small.rescale(placed.camera.width // f, placed.camera.height // f)
    frames, pinhole = [], small
    for name, c2w in zip(placed.names, placed.poses, strict=True):
        img = read_png(images / name)
        assert img is not None  # list_images decoded it
        if f > 1:
            img = cv2.resize(img, (small.width, small.height), interpolation=cv2.INTER_AREA)
        if small.model_name != "PINHOLE":
            bitmap, pinhole = pycolmap.undistort_image(pycolmap.UndistortCameraOptions(),
                                                       pycolmap.Bitmap.from_array(np.ascontiguousarray(img)), small)
            img = bitmap.to_array()
        path = f"images/{Path(name).stem}.png"
        write_png(out / path, img)
        frames.append({"file_path": path, "transform_matrix": c2w.tolist()})
    fx, fy, cx, cy = (float(v) for v in pinhole.params[:4])
    camera = Camera(fx, fy, cx, cy, pinhole.width, pinhole.height)
    meta = {"camera_model": "PINHOLE", "fl_x": fx, "fl_y": fy, "cx": cx, "cy": cy, "w": camera.width,
            "h": camera.height, "frames": frames,
            "nerfgym": {"format": POSES_FORMAT, "format_version": POSES_FORMAT_VERSION, "kind": "sfm",
                        "config": {"poses": asdict(config)}, "scale": config.scale,
                        "scene_box": scene_box(placed.poses, camera, placed.points), "sfm": asdict(report)}}
    write_points(out / POINTS_FILE, placed.points, placed.colours, placed.tracks, {"poses": asdict(config)})
    atomic_write_json(out / "transforms.json", meta)  # last: a dataset with a transforms.json has its points

