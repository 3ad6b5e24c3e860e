"""Write a capture as a `transforms.json` dataset that nerfstudio and instant-ngp read.

Layout: ``road_network.json`` and ``scene.json`` (copies of the town's), ``images/`` (RGB PNG),
``depth/`` (16-bit PNG, millimetres, 0 = unknown, nerfstudio's convention), ``semantics/`` (uint8
PNG of :class:`~nerfgym.town.config.Label`) and ``transforms.json``. The JSON is written last, so
a folder with one is complete. nerfgym's own metadata (format version, the producing config, the
scene box) sits under the ``"nerfgym"`` key, which other tools ignore. With pose noise,
``transform_matrix`` holds the noisy pose, ``true_transform_matrix`` the true one, and ``"pose_noise"`` is true
(the fit then refines the poses by default).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol

import numpy as np
from tqdm.auto import tqdm

from nerfgym.cameras import Camera
from nerfgym.io import atomic_write_json, depth_to_png16, write_png
from nerfgym.scene_folder import ROADS_FILE, SCENE_FILE

CAPTURE_FORMAT = "nerfgym.capture"
CAPTURE_FORMAT_VERSION = 1
BATCH = 8  # cameras per render call


class LabelRenderer(Protocol):
    def render_with_labels(self, c2w: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def write_capture(out_dir: str | os.PathLike, renderer: LabelRenderer, c2w: np.ndarray, camera: Camera, *,
                  kind: str, config: dict, scene_box: np.ndarray, true_c2w: np.ndarray | None = None,
                  progress: bool = True) -> Path:
    """Render every pose and write the dataset; returns the path of ``transforms.json``.

    c2w: (N, 4, 4) poses written to ``transform_matrix``. With pose noise, ``true_c2w`` holds the
    true poses: the images are rendered there, and both are written.
    """
    out_dir = Path(out_dir)
    render_c2w = true_c2w if true_c2w is not None else c2w
    frames = []
    bar = tqdm(total=len(c2w), desc=f"capture {kind}", unit="img", disable=not progress)
    for a in range(0, len(c2w), BATCH):
        rgb, depth, labels = renderer.render_with_labels(render_c2w[a:a + BATCH], camera)
        for k in range(len(rgb)):
            i = a + k
            name = f"frame_{i:05d}.png"
            write_png(out_dir / "images" / name, rgb[k])
            write_png(out_dir / "depth" / name, depth_to_png16(depth[k]))
            write_png(out_dir / "semantics" / name, labels[k])
            frame = {"file_path": f"images/{name}", "depth_file_path": f"depth/{name}",
                     "semantics_file_path": f"semantics/{name}", "transform_matrix": c2w[i].tolist()}
            if true_c2w is not None:
                frame["true_transform_matrix"] = true_c2w[i].tolist()
            frames.append(frame)
        bar.update(len(rgb))
    bar.close()
    meta = {
        "camera_model": "OPENCV",
        "fl_x": camera.fx, "fl_y": camera.fy, "cx": camera.cx, "cy": camera.cy,
        "w": camera.width, "h": camera.height,
        "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
        "frames": frames,
        "nerfgym": {
            "format": CAPTURE_FORMAT, "format_version": CAPTURE_FORMAT_VERSION, "kind": kind,
            "config": config, "scene_box": np.asarray(scene_box).tolist(), "depth_unit": "mm",
            "road_network": ROADS_FILE, "scene": SCENE_FILE, "pose_noise": true_c2w is not None,
        },
    }
    path = out_dir / "transforms.json"
    atomic_write_json(path, meta)
    return path
