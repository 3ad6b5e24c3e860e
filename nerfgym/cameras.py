"""Frames, units and camera matrices: the one place nerfgym defines them.

Every other module imports these helpers instead of re-deriving a convention.

* **World frame**: metres, x east, y north, z up; the ground is z = 0. Yaw is measured from +x,
  counter-clockwise, in radians (degrees appear only in reports).
* **Camera frame**: OpenGL / NeRF convention, as instant-ngp and nerfstudio write
  `transforms.json`: the camera looks down its -z axis, +y is up in the image, +x is right
  (COLMAP's cameras convert with :data:`OPENGL_FROM_OPENCV`).
* **Poses**: ``c2w`` is a 4x4 camera-to-world matrix (``T_world_cam``) in that convention.
* **Intrinsics**: a pinhole :class:`Camera` (fx, fy, cx, cy in pixels; width, height). Pixel
  (u, v) has its centre at (u + 0.5, v + 0.5); v grows downwards in the image.
* **Depth**: float32 metres along the camera's viewing axis (-z), not along the ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nerfgym.cars import RACECAR
from nerfgym.errors import ConfigError

UP = np.array([0.0, 0.0, 1.0])  # world up (+z)
OPENGL_FROM_OPENCV = np.diag([1.0, -1.0, -1.0])
"""Camera axes: OpenCV's and COLMAP's (x right, y down, looking along +z) to ours; ``R_ours = R_opencv @ this``."""


@dataclass(frozen=True)
class Camera:
    """A pinhole camera without distortion."""

    fx: float
    """Focal length along image x [px]."""
    fy: float
    """Focal length along image y [px]."""
    cx: float
    """Principal point x [px], measured from the left image edge."""
    cy: float
    """Principal point y [px], measured from the top image edge."""
    width: int
    """Image width [px]."""
    height: int
    """Image height [px]."""

    def __post_init__(self) -> None:
        if not (self.width > 0 and self.height > 0):
            raise ConfigError(f"Camera: width and height must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ConfigError(f"Camera: fx and fy must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> Camera:
        """Square pixels, principal point at the image centre, horizontal field of view in degrees."""
        if not 0 < hfov_deg < 180:
            raise ConfigError(f"Camera.from_fov: hfov_deg must be in (0, 180), got {hfov_deg}")
        f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2)
        return cls(f, f, width / 2, height / 2, int(width), int(height))

    def scaled(self, factor: float) -> Camera:
        """The same camera at ``factor`` times the resolution (the same field of view)."""
        w, h = max(1, round(self.width * factor)), max(1, round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return Camera(self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, w, h)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def directions(self) -> np.ndarray:
        """Unnormalised ray directions through the pixel centres, camera frame.

        Returns (height, width, 3) float64 with z = -1, so a hit at ray parameter t has depth t.
        """
        u = (np.arange(self.width) + 0.5 - self.cx) / self.fx
        v = (np.arange(self.height) + 0.5 - self.cy) / self.fy
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, -vv, -np.ones_like(uu)], axis=-1)


def camera_rays(c2w: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """World-frame rays of every pixel of every camera.

    c2w: (N, 4, 4) camera-to-world poses (OpenGL convention).
    Returns origins (N, H, W, 3) and directions (N, H, W, 3), float64. The directions are
    unnormalised with unit component along the viewing axis: ``depth = t``.
    """
    c2w = np.asarray(c2w, dtype=np.float64)
    d_cam = camera.directions()
    dirs = np.einsum("nij,hwj->nhwi", c2w[:, :3, :3], d_cam)
    origins = np.broadcast_to(c2w[:, None, None, :3, 3], dirs.shape)
    return origins, dirs


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = UP) -> np.ndarray:
    """(4, 4) c2w of a camera at ``eye`` looking at ``target`` (world frame, metres)."""
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:
        raise ConfigError("look_at: viewing direction is parallel to the up vector")
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, cam_up, -forward, eye
    return c2w


def pose_from_xyyaw(x: float, y: float, yaw: float, height: float, pitch: float = 0.0) -> np.ndarray:
    """(4, 4) c2w of a camera at ground position (x, y) [m] looking along ``yaw`` [rad].

    ``height`` is above the ground [m]; ``pitch`` [rad] tilts the view, negative looks down.
    """
    return poses_from_xyyaw(np.array([x]), np.array([y]), np.array([yaw]), height, pitch)[0]


def poses_from_xyyaw(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, height: float, pitch: float = 0.0) -> np.ndarray:
    """Vectorised :func:`pose_from_xyyaw`: arrays (N,) -> c2w (N, 4, 4). The camera stays level (no roll)."""
    x, y, yaw = (np.asarray(v, dtype=np.float64) for v in (x, y, yaw))
    c, s, cp, sp = np.cos(yaw), np.sin(yaw), math.cos(pitch), math.sin(pitch)
    c2w = np.zeros((len(yaw), 4, 4))
    c2w[:, :3, 0] = np.stack([s, -c, np.zeros_like(c)], -1)  # right = forward x up, normalised
    c2w[:, :3, 1] = np.stack([-sp * c, -sp * s, np.full_like(c, cp)], -1)  # up = right x forward
    c2w[:, :3, 2] = -np.stack([c * cp, s * cp, np.full_like(c, sp)], -1)  # the camera looks down -z
    c2w[:, :3, 3] = np.stack([x, y, np.full_like(c, height)], -1)
    c2w[:, 3, 3] = 1.0
    return c2w


def offset_c2w(c2w: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Cameras c2w (N, 4, 4) moved by ``offsets`` (N, 3): up by [m], pitched up by [rad] (about the camera's x)
    and rolled left by [rad] (about its viewing axis), as a car's camera moves on its suspension."""
    dz, pitch, roll = np.asarray(offsets, np.float64).T
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    zero, one = np.zeros_like(cp), np.ones_like(cp)
    rx = np.stack([one, zero, zero, zero, cp, -sp, zero, sp, cp], -1).reshape(-1, 3, 3)
    rz = np.stack([cr, -sr, zero, sr, cr, zero, zero, zero, one], -1).reshape(-1, 3, 3)
    out = np.array(c2w, np.float64, copy=True)
    out[:, :3, :3] = out[:, :3, :3] @ rx @ rz
    out[:, 2, 3] += dz
    return out


@dataclass(frozen=True)
class CarCamera:
    """The car's camera: where it sits on the car and how it looks. The one definition that the env's
    observations and the ground capture share."""

    height: float = RACECAR.camera_height
    """Height above the ground [m] (the racecar's; the env and the capture set their car's)."""
    pitch: float = -5.0
    """Pitch [deg]; negative looks down."""
    forward: float = RACECAR.camera_forward
    """Distance ahead of the car's reference point (mid-wheelbase), along the car [m] (the racecar's)."""
    hfov_deg: float = 90.0
    """Horizontal field of view [deg]."""

    def __post_init__(self) -> None:
        if not (0 < self.height < math.inf and -90 < self.pitch < 90 and 0 < self.hfov_deg < 180
                and math.isfinite(self.forward)):
            raise ConfigError(f"CarCamera: height in (0, inf) m, pitch in (-90, 90) deg, hfov_deg in (0, 180) deg and "
                              f"a finite forward [m] expected, got {self}")

    def c2w(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """(N, 4, 4) c2w of the cameras of cars at (x, y) [m] (N,) with body yaw (N,) [rad]."""
        x, y, yaw = (np.asarray(v, dtype=np.float64) for v in (x, y, yaw))
        return poses_from_xyyaw(x + self.forward * np.cos(yaw), y + self.forward * np.sin(yaw), yaw, self.height,
                                math.radians(self.pitch))

    def intrinsics(self, width: int, height: int) -> Camera:
        """The pinhole camera of a ``width`` x ``height`` image."""
        return Camera.from_fov(width, height, self.hfov_deg)


def yaw_of(c2w: np.ndarray) -> float:
    """Yaw [rad] of a camera's viewing direction projected on the ground plane."""
    forward = -np.asarray(c2w)[:3, 2]
    return math.atan2(forward[1], forward[0])


def rotation_from_axis_angle(rotvec: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a rotation vector [rad] (Rodrigues)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec)
    if angle < 1e-12:
        return np.eye(3)
    k = rotvec / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def project(points: np.ndarray, c2w: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Project world points into one camera.

    points: (M, 3) world frame. Returns pixel coordinates (M, 2) as (u, v) with the top-left
    corner of the image at (0, 0), and depth (M,) along the viewing axis [m].
    """
    w2c = np.linalg.inv(np.asarray(c2w, dtype=np.float64))
    p = np.asarray(points, dtype=np.float64) @ w2c[:3, :3].T + w2c[:3, 3]
    depth = -p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):  # a point in the camera's plane: infinite (u, v), depth 0
        u = camera.fx * p[:, 0] / depth + camera.cx
        v = -camera.fy * p[:, 1] / depth + camera.cy
    return np.stack([u, v], axis=-1), depth
