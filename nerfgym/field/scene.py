"""What a fit reads from its dataset besides the pictures: the scene's scale, the box the field lives in, and which
views are held out."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nerfgym.data.transforms import Dataset
from nerfgym.errors import DatasetError
from nerfgym.scale import check_scale, road_scale, scaled

BOX_BELOW, BOX_ABOVE = 0.05, 0.1  # [m] at scale 1: the scene box's padding under the ground and over its top


def scene_scale(ds: Dataset, roads: Path | None = None) -> float:
    """The scale (:mod:`nerfgym.scale`) of the scene ``ds`` shows: its town config's ``scale`` (``nerfgym town``
    writes the town config into the transforms.json's ``nerfgym.config.town``), else that of the road network
    ``roads`` if the file exists (its median lane width: a user's town, or a capture older than the scale), else
    the dataset's own ``nerfgym.scale`` (``nerfgym poses`` writes it: 10 for a capture in real metres), else 1, the
    reference town's."""
    config = ds.metadata.get("config") if isinstance(ds.metadata, dict) else None
    town = config.get("town") if isinstance(config, dict) else None
    if isinstance(town, dict) and town.get("scale") is not None:
        return check_scale(town["scale"], f"{ds.path}: nerfgym.config.town.scale")
    if roads is not None and Path(roads).exists():
        from nerfgym.town.roads import load_road_network

        return road_scale(load_road_network(roads))
    if isinstance(ds.metadata, dict) and ds.metadata.get("scale") is not None:
        return check_scale(ds.metadata["scale"], f"{ds.path}: nerfgym.scale")
    return 1.0


def scene_box(ds: Dataset, scale: float = 1.0) -> np.ndarray:
    """(2, 3) box [m] the field lives in: the dataset's ``scene_box`` padded a little below the ground and above its
    top (by lengths that follow the scene's ``scale``)."""
    box = ds.metadata.get("scene_box")
    if box is None:
        raise DatasetError(f"{ds.path}: no 'nerfgym.scene_box'; add the box the field lives in, in metres: "
                           '"nerfgym": {"scene_box": [[xmin, ymin, 0], [xmax, ymax, zmax]]} (nerfgym poses writes it)')
    box = np.array(box, dtype=np.float64)
    box[0, 2] -= scaled(BOX_BELOW, scale)
    box[1, 2] += scaled(BOX_ABOVE, scale)
    return box


def split(n: int, every: int) -> tuple[np.ndarray, np.ndarray]:
    """Train and held-out image indices: every ``every``-th image (from the 5th) is held out."""
    held = np.arange(n) % every == every // 2
    return np.flatnonzero(~held), np.flatnonzero(held)
