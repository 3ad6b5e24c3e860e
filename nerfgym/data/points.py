"""A reconstruction's points beside its ``transforms.json`` (``points3d.npz``): what ``nerfgym poses`` writes and
the fit's points prior reads (``FieldConfig.points_prior_fraction``).

Positions (M, 3) [m] in the world frame, colours (M, 3) uint8, and the frames of ``transforms.json`` that saw each
point: ``track`` holds every point's frames one after another, ``track_start`` (M + 1,) where each point's begin.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from nerfgym.io import read_npz_artifact, write_npz_artifact

POINTS_FILE, POINTS_FORMAT, POINTS_VERSION = "points3d.npz", "nerfgym.points", 1


def write_points(path: str | os.PathLike, xyz: np.ndarray, rgb: np.ndarray, tracks: list[np.ndarray],
                 config: dict) -> None:
    """The points, their colours and each one's frames (``tracks``, M arrays) as one artifact, with the ``config``
    of the reconstruction that made them."""
    starts = np.concatenate([[0], np.cumsum([len(t) for t in tracks])]).astype(np.int64)
    track = np.concatenate(tracks).astype(np.int32) if tracks else np.zeros(0, np.int32)
    write_npz_artifact(path, {"format": POINTS_FORMAT, "format_version": POINTS_VERSION, "config": config},
                       {"xyz": np.asarray(xyz, np.float32), "rgb": np.asarray(rgb, np.uint8), "track": track,
                        "track_start": starts})


@dataclass(frozen=True)
class SeenPoints:
    """The points seen by some of the given frames: positions (M, 3) [m], colours (M, 3) in [0, 1], and one
    (``point``, ``frame``) pair per such frame that saw a point."""

    xyz: np.ndarray
    rgb: np.ndarray
    point: np.ndarray
    frame: np.ndarray

    def within(self, frames: np.ndarray, inside: Callable[[np.ndarray], np.ndarray]) -> SeenPoints | None:
        """The points whose xy ``inside`` keeps (a test of points (M, 2) [m]), as the frames ``frames`` (sorted
        indices into this set's frame numbers) saw them, renumbered as positions in ``frames``; None if none is."""
        position = np.full(max(int(self.frame.max()), int(frames.max(initial=0))) + 1, -1, np.int64)
        position[frames] = np.arange(len(frames))
        keep = inside(self.xyz[self.point, :2]) & (position[self.frame] >= 0)
        return replace(self, point=self.point[keep], frame=position[self.frame[keep]]) if keep.any() else None

    @classmethod
    def load(cls, path: str | os.PathLike, frames: np.ndarray) -> SeenPoints | None:
        """The points of ``path`` that ``frames`` (indices into transforms.json) saw; None if they saw none."""
        _, a = read_npz_artifact(path, POINTS_FORMAT, POINTS_VERSION, "reconstructed points")
        if len(a["track_start"]) != len(a["xyz"]) + 1 or a["track_start"][-1] != len(a["track"]):
            from nerfgym.errors import ArtifactError

            raise ArtifactError(f"{path}: track_start does not index track for {len(a['xyz'])} points")
        point = np.repeat(np.arange(len(a["xyz"])), np.diff(a["track_start"]))
        keep = np.isin(a["track"], frames)
        if not keep.any():
            return None
        return cls(a["xyz"].astype(np.float64), a["rgb"].astype(np.float64) / 255.0, point[keep],
                   a["track"][keep].astype(np.int64))
