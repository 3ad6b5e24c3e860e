"""The field's two backends behind one interface, and the checkpoint a run folder keeps one in.

A backend (:class:`~nerfgym.field.voxel.VoxelField`, :class:`~nerfgym.field.hashgrid.HashGridField`)
has ``render(origins, dirs)``, ``train_step(...)``, ``raw_grid()``, ``state()`` / ``load_state()`` and
``background``; :func:`make_backend` hands one out in metres, fitted in the scene's units
(:mod:`nerfgym.field.units`). ``checkpoint.npz`` holds a backend's state under ``field/``, the trainer's under
``poses/``, and a JSON header (see :mod:`nerfgym.field.run` for what it carries).
"""

from __future__ import annotations

import os

import numpy as np

from nerfgym.cameras import Camera
from nerfgym.field.config import FieldConfig
from nerfgym.field.units import SceneUnits, in_scene_units
from nerfgym.io import read_npz_artifact
from nerfgym.scale import at_scale, check_scale

CHECKPOINT = "checkpoint.npz"
CHECKPOINT_FORMAT = "nerfgym.field_checkpoint"
CHECKPOINT_VERSION = 1  # the standalone header keys came later, as optional keys: old checkpoints still read


def choose_backend(name: str) -> str:
    """Resolve "auto": the torch hash grid on a CUDA GPU, the numba voxel grid on a CPU."""
    if name != "auto":
        return name
    try:
        import torch

        return "hashgrid" if torch.cuda.is_available() else "voxel"
    except ImportError:
        return "voxel"


def make_backend(cfg: FieldConfig, box: np.ndarray, ground_colour: np.ndarray, seed: int = 0,
                 scale: float = 1.0) -> SceneUnits:
    """A fresh field of ``cfg``'s backend over ``box`` (2, 3) [m] of a scene of ``scale`` (``cfg`` is resolved
    for it), with background ground colour (3,) in [0, 1]: a :class:`~nerfgym.field.voxel.VoxelField` or a
    :class:`~nerfgym.field.hashgrid.HashGridField` (whose initialisation and sampling ``seed`` seeds; the voxel
    grid starts from constants), fitted in scene units and seen in metres (:class:`SceneUnits`)."""
    scale = check_scale(scale, "field: scene scale")
    cfg = at_scale(cfg, scale)
    name = choose_backend(cfg.backend)
    cfg.refuse_voxel_only(name, scale)
    inner, inner_box = in_scene_units(cfg, scale), np.asarray(box, np.float64) / scale
    if name == "voxel":
        from nerfgym.field.voxel import VoxelField

        return SceneUnits(VoxelField(inner, inner_box, ground_colour), scale)
    from nerfgym.field.hashgrid import HashGridField

    return SceneUnits(HashGridField(inner, inner_box, ground_colour, seed), scale)


def pixel_directions(camera: Camera) -> np.ndarray:
    """(H * W, 3) unit ray directions of every pixel centre, camera frame (OpenGL)."""
    d = camera.directions().reshape(-1, 3)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def render_views(field, c2w: np.ndarray, camera: Camera, batch: int = 64) -> tuple[np.ndarray, ...]:
    """Render views of a field at poses c2w (N, 4, 4): rgb (N, H, W, 3) float in [0, 1], depth (N, H, W) [m]
    along the camera axis, opacity (N, H, W); ``batch`` cameras per call of ``field.render``."""
    dirs_cam = pixel_directions(camera)
    out: list[list[np.ndarray]] = [[], [], []]
    for a in range(0, len(c2w), batch):
        poses = np.asarray(c2w[a:a + batch], np.float64)
        origins = np.repeat(poses[:, :3, 3], len(dirs_cam), axis=0)
        dirs = np.concatenate([dirs_cam @ pose[:3, :3].T for pose in poses])
        rgb, dist, acc = field.render(origins, dirs)
        shape = (len(poses), camera.height, camera.width)
        out[0].append(rgb.reshape(*shape, 3))
        out[1].append((dist.reshape(len(poses), -1) * -dirs_cam[:, 2]).reshape(shape))
        out[2].append(acc.reshape(shape))
    return tuple(np.concatenate(v) for v in out)


def render_image(field, c2w: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render one view of a field at pose c2w (4, 4): rgb (H, W, 3) float in [0, 1], depth (H, W) [m] along the
    camera axis, opacity (H, W)."""
    rgb, depth, acc = render_views(field, np.asarray(c2w)[None], camera)
    return rgb[0], depth[0], acc[0]


def read_checkpoint(path: str | os.PathLike, arrays: bool = True,
                    skip: tuple[str, ...] = ()) -> tuple[dict, dict[str, np.ndarray]]:
    """Read and validate a checkpoint: (header, arrays). Raises ArtifactError if truncated or corrupt.

    With ``arrays=False`` only the header is read (the arrays of a 512-vertex grid are ~1 GB); ``skip`` names
    arrays not to read.
    """
    return read_npz_artifact(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "checkpoint", arrays, skip=skip)


TRAINING_ONLY = ("field/m", "field/v")  # the voxel grid's Adam moments, which rendering and baking do not read


def field_from_checkpoint(header: dict, arrays: dict[str, np.ndarray]) -> SceneUnits:
    """The field a checkpoint holds (its header with the standalone keys, its arrays), restored from them alone."""
    field = make_backend(FieldConfig.from_dict(header["config"]), np.asarray(header["box"], np.float64),
                         np.asarray(header["background"][2]), scale=checkpoint_scale(header))
    field.load_state({k[6:]: v for k, v in arrays.items() if k.startswith("field/")})
    return field


def checkpoint_scale(header: dict) -> float:
    """The scene scale a checkpoint header holds; 1 for a checkpoint older than scales, which was fitted as one."""
    return float(header.get("scale", 1.0))


def checkpoint_seed(header: dict) -> int:
    """The fit's seed a checkpoint header holds (older checkpoints kept it inside their config)."""
    return int(header.get("seed", header["config"].get("seed", 0)))
