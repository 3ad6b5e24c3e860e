"""The whole ``nerfgym bake`` stage: a run folder in, a scene folder out.

:func:`bake_run` reads a run's checkpoint (:func:`nerfgym.field.run.load_field`; and its aerial dataset, when it
is still where it was fitted) and writes the scene folder :mod:`nerfgym.scene_folder` describes:
``volumetric.npz``, ``surface.npz``, and the road network and town layout kept in the checkpoint.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from nerfgym.bake.config import SurfaceBakeConfig
from nerfgym.bake.surface import bake_surface
from nerfgym.bake.volumetric import bake_volumetric
from nerfgym.errors import ArtifactError
from nerfgym.field.run import CHECKPOINT, load_field
from nerfgym.grid import SOLID
from nerfgym.io import atomic_write_bytes
from nerfgym.render.volumetric import VolumetricRenderer
from nerfgym.scale import scaled
from nerfgym.scene_folder import (
    LEGACY_VOLUMETRIC_FILE,
    ROADS_FILE,
    SCENE_FILE,
    SURFACE_FILE,
    VOLUMETRIC_FILE,
    SurfaceField,
    VolumetricField,
)


def bake_run(run: str | os.PathLike, out: str | os.PathLike, surface: SurfaceBakeConfig | None = SurfaceBakeConfig(),
             roads: str | os.PathLike | None = None) -> tuple[VolumetricField, SurfaceField | None]:
    """Freeze ``run``'s field (its EMA weights) into ``out/volumetric.npz`` and ``out/surface.npz`` (opaque
    surfaces, unless ``surface`` is None, its options filled for the run's scale); write the road network (the
    run's, or ``roads``: a road network JSON for a run fitted without one) and, when the dataset came from a
    reference town, its ``scene.json`` beside them. Needs the run folder alone; the surfaces' colours are fitted to
    its aerial training images too when its dataset is still where it was fitted."""
    from nerfgym.data.transforms import load_transforms
    from nerfgym.field.scene import split
    from nerfgym.town.roads import load_road_network

    fitted = load_field(run)
    roads_json = fitted.road_network_json
    if roads is not None:
        load_road_network(roads)  # checked: a bad file is named before anything is written
        roads_json = Path(roads).read_text()
    if roads_json is None:
        raise ArtifactError(f"{Path(run) / CHECKPOINT}: the run has no road network (there was none beside its "
                            "dataset when it was fitted); a scene needs one: give --roads FILE (nerfgym roads writes "
                            "one)")
    raw, step = fitted.field.raw_grid()  # densities per metre, as the scene folder has them
    config = {"field": fitted.config.to_dict(), "scale": fitted.scale, "run": str(Path(run).resolve()),
              "steps": fitted.step, "town": fitted.town, "roads": None if roads is None else str(Path(roads).resolve())}
    # a field whose air was cleared holds little to see past one cell: 34 dB against it with 1, 39 with 4, 1.4x faster
    margin = 1 if fitted.config.haze_threshold > 0 else 4
    volumetric = bake_volumetric(raw, fitted.box, step, fitted.field.background, config,
                                 fitted.config.occupancy_threshold, scaled(SOLID, fitted.scale, -1), margin=margin)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    volumetric.save(out / VOLUMETRIC_FILE)
    (out / LEGACY_VOLUMETRIC_FILE).unlink(missing_ok=True)  # an older bake's, which would sit beside it unread
    atomic_write_bytes(out / ROADS_FILE, roads_json.encode())
    if fitted.scene_json is not None:
        atomic_write_bytes(out / SCENE_FILE, fitted.scene_json.encode())
    if surface is None:
        return volumetric, None
    aerial = None
    if Path(fitted.dataset).exists():
        ds = load_transforms(fitted.dataset)
        train, _ = split(len(ds), fitted.config.holdout_every)
        aerial = ds.subset(train)
    else:
        warnings.warn(f"{fitted.dataset}: the run's aerial dataset is gone; the surfaces' colours are fitted to the "
                      "field's street-level renders alone", stacklevel=2)
    surf = bake_surface(raw, fitted.box, fitted.field.background, config, VolumetricRenderer(volumetric),
                        load_road_network(out / ROADS_FILE), aerial, surface, fitted.scale,
                        (fitted.town or {}).get("car"))
    surf.save(out / SURFACE_FILE)
    return volumetric, surf
