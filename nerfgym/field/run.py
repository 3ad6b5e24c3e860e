"""A fitted run, from its checkpoint alone: what baking and rendering need.

Besides what resuming needs, a checkpoint's header carries the config, the scene's scale, the scene box [m], the
background colours, the road colour, the town config and the text of the road network and the town
layout (``scene.json``) found beside the dataset. :func:`load_field` restores the field from that
alone, so a run bakes and renders after its dataset has moved or gone; only fitting, and the held-out
aerial views of :func:`nerfgym.field.evaluate.evaluate`, read the aerial images. A tiled run folder
(:mod:`nerfgym.field.tiles`) loads as one field, its tiles stitched.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nerfgym.errors import ArtifactError
from nerfgym.field.backend import (
    CHECKPOINT,
    TRAINING_ONLY,
    checkpoint_scale,
    field_from_checkpoint,
    make_backend,
    read_checkpoint,
)
from nerfgym.field.config import FieldConfig
from nerfgym.field.tiles import TILES_FILE, read_tiles, stitch_into
from nerfgym.scale import at_scale


@dataclass(frozen=True)
class FittedField:
    """A fitted run as baking and rendering see it: its field (EMA weights) and the header's facts."""

    field: Any
    """The backend, restored from its state: ``render(origins, dirs)``, ``raw_grid()``, ``background``."""
    config: FieldConfig
    """The config it was fitted with, resolved for its scene's scale."""
    scale: float
    """The scene's scale (:mod:`nerfgym.scale`): 1 for the reference town, and for a checkpoint older than scales."""
    box: np.ndarray
    """(2, 3) float64 [m]: the scene box's min and max corners."""
    step: int
    """Training steps done."""
    road_colour: np.ndarray | None
    """(3,) in [0, 1]: the road prior's colour, or None without the prior."""
    town: dict | None
    """The reference town's TownConfig (as a dict) if the dataset was captured from one."""
    road_network_json: str | None
    """The text of the road network beside the dataset (or given to the fit), None if there was none."""
    scene_json: str | None
    """The text of the reference town's ``scene.json`` beside the road network, None if there was none."""
    dataset: str
    """Where the aerial dataset was when the run was fitted (it may have moved since)."""

    @classmethod
    def from_header(cls, header: dict, field: Any) -> FittedField:
        """From a checkpoint header with the standalone keys (see the module docstring) and its field."""
        road, scale = header["road_colour"], checkpoint_scale(header)
        return cls(field, at_scale(FieldConfig.from_dict(header["config"]), scale), scale,
                   np.asarray(header["box"], np.float64), int(header["step"]),
                   None if road is None else np.asarray(road, np.float64), header["town"], header["road_network_json"],
                   header["scene_json"], header["dataset"])


def load_field(run: str | os.PathLike) -> FittedField:
    """Restore a run folder's field from its checkpoint alone.

    A checkpoint written before runs stood alone lacks the background and the town: it is rebuilt through
    the dataset it was fitted on, as fitting does, and ArtifactError says so if that dataset is gone.
    """
    path = Path(run) / CHECKPOINT
    if (Path(run) / TILES_FILE).exists():  # a tiled fit: its tiles stitched into one field of the whole box
        spec = read_tiles(run)
        header, _ = read_checkpoint(Path(run) / spec["tiles"][0]["run"] / CHECKPOINT, arrays=False)
        header = {**header, "box": spec["box"], "config": spec["config"], "dataset": spec["dataset"]}
        field = make_backend(FieldConfig.from_dict(spec["config"]), np.asarray(spec["box"], np.float64),
                             np.asarray(header["background"][2]), scale=spec["scale"])
        header["step"] = stitch_into(field, run, spec)[0]
        return FittedField.from_header(header, field)
    header, _ = read_checkpoint(path, arrays=False)
    if "background" not in header:
        dataset = Path(header["dataset"])
        if not dataset.exists():
            raise ArtifactError(f"{path}: written before checkpoints carried their background and town, so it needs "
                                f"the dataset it was fitted on, {dataset}, which is gone; put the dataset back there, "
                                "or refit")
        from nerfgym.field.trainer import Trainer

        trainer = Trainer.from_run(run)
        return FittedField.from_header(trainer.header(), trainer.field)
    header, arrays = read_checkpoint(path, skip=TRAINING_ONLY)
    return FittedField.from_header(header, field_from_checkpoint(header, arrays))
