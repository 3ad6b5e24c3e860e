"""Bake a fitted run into a scene folder the env loads: ``baked.npz`` plus the town's road graph (and layout)."""

from __future__ import annotations

import os
from pathlib import Path

from nerfgym.field.evaluate import load_run
from nerfgym.io import atomic_write_bytes
from nerfgym.render.baked import BakedField, bake

BAKED_FILE = "baked.npz"


def bake_run(run: str | os.PathLike, out: str | os.PathLike) -> BakedField:
    """Freeze ``run``'s field (its EMA weights) into ``out/baked.npz``; copy ``road_network.json`` and, when
    the dataset came from a reference town, ``scene.json`` beside it."""
    tr = load_run(run)
    raw, step = tr.field.raw_grid()
    town = tr.ds.metadata.get("config", {}).get("town") if isinstance(tr.ds.metadata, dict) else None
    config = {"field": tr.config.to_dict(), "run": str(Path(run).resolve()), "steps": tr.step, "town": town}
    # a field whose air was cleared holds little to see past one cell: 34 dB against it with 1, 39 with 4, 1.4x faster
    margin = 1 if tr.config.haze_threshold > 0 else 4
    baked = bake(raw, tr.box, step, tr.field.background, config, tr.config.occupancy_threshold, margin=margin)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    baked.save(out / BAKED_FILE)
    atomic_write_bytes(out / "road_network.json", tr.roads_path.read_bytes())
    scene = tr.roads_path.parent / "scene.json"
    if scene.exists():
        atomic_write_bytes(out / "scene.json", scene.read_bytes())
    return baked
