"""Bake a fitted run into a scene folder the env loads: ``baked.npz`` plus the town's road graph (and layout)."""

from __future__ import annotations

import os
from pathlib import Path

from nerfgym.errors import ArtifactError
from nerfgym.field.run import CHECKPOINT, load_field
from nerfgym.io import atomic_write_bytes
from nerfgym.render.baked import BakedField, bake

BAKED_FILE = "baked.npz"


def bake_run(run: str | os.PathLike, out: str | os.PathLike) -> BakedField:
    """Freeze ``run``'s field (its EMA weights) into ``out/baked.npz``; write the road network and, when the
    dataset came from a reference town, its ``scene.json`` beside it. Needs the run folder alone."""
    fitted = load_field(run)
    if fitted.road_network_json is None:
        raise ArtifactError(f"{Path(run) / CHECKPOINT}: the run has no road network (there was none beside its "
                            "dataset, nor given by --roads, when it was fitted); a scene needs one")
    raw, step = fitted.field.raw_grid()
    config = {"field": fitted.config.to_dict(), "run": str(Path(run).resolve()), "steps": fitted.step,
              "town": fitted.town}
    # a field whose air was cleared holds little to see past one cell: 34 dB against it with 1, 39 with 4, 1.4x faster
    margin = 1 if fitted.config.haze_threshold > 0 else 4
    baked = bake(raw, fitted.box, step, fitted.field.background, config, fitted.config.occupancy_threshold,
                 margin=margin)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    baked.save(out / BAKED_FILE)
    atomic_write_bytes(out / "road_network.json", fitted.road_network_json.encode())
    if fitted.scene_json is not None:
        atomic_write_bytes(out / "scene.json", fitted.scene_json.encode())
    return baked
