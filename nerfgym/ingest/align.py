"""A reconstruction up to a similarity, placed in nerfgym's world frame (``nerfgym poses``, :mod:`.sfm`).

Two steps. The plane through most of the reconstruction's points, facing the cameras (RANSAC), is levelled and
moved to z = 0. Then, with GPS, the similarity that best maps the camera centres onto their GPS positions
horizontally (Umeyama's least squares) gives the scale, the heading and the position. The altitudes are not used:
they are GPS's worst axis, and a camera's own GPS drifts (114 m over the 2.5-minute caliterra flight), while the
ground plane fixes the tilt more finely than they could. Without GPS, a known distance between two cameras gives
the scale, and the first camera the heading. The scene box is what the placed cameras see.
"""

from __future__ import annotations

import numpy as np

from nerfgym.cameras import UP, Camera, rotation_from_axis_angle
from nerfgym.errors import ConfigError, DatasetError


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The similarity (scale s, rotation R (k, k), translation t (k,)) minimising sum |s R src + t - dst|^2 over
    points (N, k) (Umeyama 1991). Written here: scipy's Rotation.align_vectors has no scale or translation."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    u, sigma, vt = np.linalg.svd(b.T @ a / len(src))
    d = np.eye(src.shape[1])
    d[-1, -1] = np.sign(np.linalg.det(u @ vt))
    rot = u @ d @ vt
    scale = float(np.trace(np.diag(sigma) @ d) / (a ** 2).sum(1).mean())
    return scale, rot, mu_d - scale * rot @ mu_s


def gps_similarity(names: list[str], flat: np.ndarray, positions: dict[str, np.ndarray], tolerance: float,
                   source: str = "GPS") -> tuple[float, np.ndarray, np.ndarray, float]:
    """The 2-D similarity (scale, rotation (2, 2), translation (2,)) from levelled camera centres (N, 3) to their
    images' GPS positions horizontally (module doc), and the median horizontal distance left between them [m];
    refused past ``tolerance`` of the positions' horizontal spread (PosesConfig)."""
    have = [k for k, n in enumerate(names) if n in positions]
    if len(have) < 3:
        raise DatasetError(f"{source}: positions for {len(have)} of the {len(names)} registered images (by file "
                           "name); at least 3 needed")
    target = np.array([positions[names[k]][:2] for k in have])
    scale, rot, t = umeyama(flat[have, :2], target)
    median = float(np.median(np.linalg.norm(scale * flat[have, :2] @ rot.T + t - target, axis=1)))
    spread = _spread(target)
    if median > tolerance * spread:
        raise DatasetError(f"{source}: the GPS positions disagree with the reconstruction: after the best similarity "
                           f"the median distance is {median:.3g} m, over {tolerance:.0%} of their {spread:.3g} m "
                           "spread (another flight's file, or its names matched to the wrong images? If the GPS is "
                           "that poor, --gps-tolerance raises the limit)")
    return scale, rot, t, median


def ground_plane(points: np.ndarray, up: np.ndarray, threshold: float, rng: np.random.Generator,
                 trials: int = 2000, max_tilt_deg: float = 30.0) -> tuple[np.ndarray, float, float]:
    """The plane n . x = d (n unit, facing ``up``) through the most points (M, 3) within ``threshold``, among
    planes tilted less than ``max_tilt_deg`` from ``up`` (RANSAC, then least squares on the inliers). Returns n,
    d and the inliers' share."""
    best, best_count = None, -1
    for _ in range(trials):
        p = points[rng.choice(len(points), 3, replace=False)]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        if np.linalg.norm(n) < 1e-12:
            continue
        n /= np.linalg.norm(n)
        n = n if n @ up >= 0 else -n
        if n @ up < np.cos(np.radians(max_tilt_deg)):
            continue
        count = int((np.abs(points @ n - n @ p[0]) < threshold).sum())
        if count > best_count:
            best, best_count = (n, float(n @ p[0])), count
    if best is None:
        raise DatasetError("structure from motion: no ground plane among the reconstructed points (none within "
                           f"{max_tilt_deg:.0f} deg of level)")
    inliers = points[np.abs(points @ best[0] - best[1]) < threshold]
    centre = inliers.mean(0)
    n = np.linalg.svd(inliers - centre)[2][2]
    n = n if n @ up >= 0 else -n
    return n, float(n @ centre), len(inliers) / len(points)


def _spread(xyz: np.ndarray) -> float:
    """RMS distance [m] of points (N, k) to their centroid."""
    return float(np.sqrt(((xyz - xyz.mean(0)) ** 2).sum(1).mean()))


def _level(n: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking the unit normal n (within 90 deg of up) onto up."""
    axis = np.cross(n, UP)
    sin = float(np.linalg.norm(axis))
    return rotation_from_axis_angle(axis / sin * np.arctan2(sin, float(n @ UP)) if sin > 1e-12 else np.zeros(3))


def align(c2w: np.ndarray, points: np.ndarray, names: list[str], positions: dict[str, np.ndarray] | None,
          known_distance: tuple[str, str, float] | None, gps_tolerance: float = 0.5, seed: int = 0,
          gps: str = "GPS"):
    """A reconstruction (cameras c2w (N, 4, 4) in OpenGL axes and points (M, 3), up to a similarity) in the world
    frame: levelled by the ground plane, placed by the GPS positions or the known distance (module doc);
    ``gps_tolerance`` and ``seed`` as in :class:`~nerfgym.ingest.sfm.PosesConfig`, ``gps`` names the positions'
    source. Returns the poses (N, 4, 4), the points (M, 3), the scale [m per unit], the median horizontal GPS
    residual [m] (or None) and the share of the points on the ground plane."""
    centres = c2w[:, :3, 3]
    up = centres.mean(0) - np.median(points, axis=0)  # where the cameras are, seen from the points
    n, d, share = ground_plane(points, up / np.linalg.norm(up), 0.005 * _spread(centres), np.random.default_rng(seed))
    level = _level(n)  # the ground's normal onto z: the ground at z = d
    flat = centres @ level.T
    gps_median = None
    if positions is not None:
        scale, rot, t, gps_median = gps_similarity(names, flat, positions, gps_tolerance, gps)
    else:
        assert known_distance is not None
        a, b, metres = known_distance
        byname = {n: k for k, n in enumerate(names)}
        for image in (a, b):
            if image not in byname:
                raise ConfigError(f"--known-distance: image {image!r} is not among the registered images")
        unit = float(np.linalg.norm(centres[byname[a]] - centres[byname[b]]))
        if not metres > 0 or unit < 1e-9:
            raise ConfigError(f"--known-distance: expected two different images and a distance > 0, got "
                              f"{known_distance}")
        scale = metres / unit
        x = (level @ c2w[0, :3, 0])[:2]  # x along the first camera's right
        x /= np.linalg.norm(x)
        rot = np.array([[x[0], x[1]], [-x[1], x[0]]])
        t = -scale * rot @ flat[:, :2].mean(0)
    world = np.eye(4)  # applied to reconstruction points: x -> scale (R2 level x) + (t, -scale d)
    world[:2, :2] = rot
    world[:3, :3] = scale * world[:3, :3] @ level
    world[:3, 3] = [*t, -scale * d]
    poses = np.empty_like(c2w)
    poses[:, :3, :3] = world[:3, :3] @ c2w[:, :3, :3] / scale
    poses[:, :3, 3] = centres @ world[:3, :3].T + world[:3, 3]
    poses[:, 3] = [0, 0, 0, 1]
    return poses, points @ world[:3, :3].T + world[:3, 3], scale, gps_median, share


def scene_box(poses: np.ndarray, camera: Camera, points: np.ndarray, reach: float = 2.0, headroom: float = 1.2,
              clearance: float = 0.5) -> list[list[float]]:
    """The box [m] a field of this capture lives in. In x and y: the ground (z = 0) that the corners and centre of
    each image see, each at most ``reach`` camera heights across from beneath it, and the points but their
    outermost 1%. In z: from the lowest points (their 0.5th percentile, times ``headroom``; a shore, a cutting) or
    0, up to ``headroom`` times the highest (their 99.9th percentile) or ``clearance`` times the cameras' median
    height, whichever is higher: structure from motion matches foliage poorly, so a drone's points often miss
    the trees it sees."""
    rows, cols = [0, 0, -1, -1, camera.height // 2], [0, -1, 0, -1, camera.width // 2]
    d = np.einsum("nij,kj->nki", poses[:, :3, :3], camera.directions()[rows, cols])  # the corners' and centre's
    eye = poses[:, None, :3, 3]
    height = np.maximum(eye[..., 2], 1e-9)
    t = np.where(d[..., 2] < 0, height / np.maximum(-d[..., 2], 1e-12), np.inf)
    across = np.minimum(t * np.linalg.norm(d[..., :2], axis=-1), reach * height)
    heading = d[..., :2] / np.maximum(np.linalg.norm(d[..., :2], axis=-1, keepdims=True), 1e-12)
    seen = (eye[..., :2] + heading * across[..., None]).reshape(-1, 2)
    lo = np.minimum(seen.min(0), np.percentile(points[:, :2], 1, axis=0))
    hi = np.maximum(seen.max(0), np.percentile(points[:, :2], 99, axis=0))
    bottom = min(0.0, headroom * float(np.percentile(points[:, 2], 0.5)))
    top = max(headroom * float(np.percentile(points[:, 2], 99.9)), clearance * float(np.median(poses[:, 2, 3])))
    return [[*map(float, lo), bottom], [*map(float, hi), max(top, 1e-3)]]
