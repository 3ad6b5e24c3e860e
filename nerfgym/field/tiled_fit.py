"""Fit a town as tiles (:mod:`nerfgym.field.tiles`): the layout and each tile's share of the steps, then each
tile's :class:`~nerfgym.field.trainer.Trainer`, one after another in this process or as Ray tasks (``executor="ray"``;
Ray comes with the rllib extra). Writes the tiled run folder's ``tiles.json`` and its ``tile_K/`` runs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.field.config import FieldConfig
from nerfgym.field.tiles import (
    EXECUTORS,
    TILES_FILE,
    TILES_FORMAT,
    TILES_VERSION,
    TileRegion,
    ground_points,
    layout,
    read_tiles,
    tile_config,
)
from nerfgym.field.trainer import Trainer
from nerfgym.io import write_artifact

RESULTS = ("steps", "seconds", "peak_rss_gb")  # what tiles.json adds to a tile's layout once it is fitted


def fit_tile(dataset: str, out: str, config: dict, roads: str | None, seed: int, scale: float, region: dict,
             desc: str, progress: bool) -> dict:
    """Fit (or resume, or leave as it is when finished) one tile's run folder; its steps, training seconds and the
    process's peak RSS [GB] so far. A module-level function of plain arguments, so that a Ray task runs it as the
    sequential loop does."""
    import resource

    trainer = Trainer(dataset, out, FieldConfig.from_dict(config), roads=roads, seed=seed, scale=scale,
                      tile=TileRegion.from_dict(region))
    trainer.resume()
    if trainer.step < trainer.config.max_steps:
        trainer.run(progress=progress, desc=desc)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux
    return {"steps": trainer.step, "seconds": trainer.elapsed, "peak_rss_gb": peak}


def fit_tiles(dataset: str | os.PathLike, out: str | os.PathLike, config: FieldConfig, n: int,
              overlap: float | None = None, roads: str | os.PathLike | None = None, seed: int = 0,
              executor: str = "sequential", address: str | None = None, progress: bool = True) -> dict:
    """Fit ``dataset`` as ``n`` tiles into the run folder ``out`` (the module docstring); rerun to resume.

    ``overlap`` [m]: fitted beyond each core on every side (None: the scene box's height). ``executor``:
    "sequential" (one tile after another, in this process) or "ray" (a Ray task per tile: a local cluster over this
    machine's cores, or the running cluster at ``address``, whose workers must see ``dataset`` and ``out`` at the
    same paths). Returns the tiles.json written."""
    from nerfgym.data.transforms import load_transforms
    from nerfgym.field.backend import choose_backend, pixel_directions
    from nerfgym.field.scene import scene_box, scene_scale, split
    from nerfgym.scale import at_scale
    from nerfgym.scene_folder import ROADS_FILE

    if executor not in EXECUTORS:
        raise ConfigError(f"fit_tiles: executor must be one of {EXECUTORS}, got {executor!r}")
    if choose_backend(config.backend) != "voxel":
        raise ConfigError(f"--tiles needs the voxel backend (the tiles are stitched on its grid); got backend "
                          f"{config.backend!r}, which resolves to {choose_backend(config.backend)!r}")
    if n < 1 or (overlap is not None and overlap < 0):
        raise ConfigError(f"fit_tiles: n >= 1 tiles and overlap >= 0 [m] expected, got {n} and {overlap}")
    ray = _ray() if executor == "ray" else None  # before any work, so that a missing Ray is said at once
    ds = load_transforms(dataset)
    roads_path = Path(roads).resolve() if roads else ds.path.parent / ROADS_FILE
    scale = scene_scale(ds, roads_path)
    box = scene_box(ds, scale)
    overlap = float(box[1, 2] - box[0, 2]) if overlap is None else float(overlap)
    tiles = layout(box, config.resolution, n, overlap)
    regions = [TileRegion.from_dict(t["region"]) for t in tiles]
    rays, total, dirs = np.zeros(len(tiles)), 0, pixel_directions(ds.camera(0))
    for i in split(len(ds), config.holdout_every)[0]:  # the training rays that meet the ground, and each tile's
        xy, down = ground_points(ds.c2w[i], dirs)
        total += int(np.count_nonzero(down))
        rays += [np.count_nonzero(down & r.inside(xy)) for r in regions]
    for t, k in zip(tiles, rays, strict=True):
        t["share"] = float(k / max(total, 1))
        t["config"] = at_scale(tile_config(config, t["resolution"], t["share"]), scale).to_dict()
    spec = {"dataset": str(ds.path.resolve()), "roads": str(roads_path), "seed": seed, "scale": scale,
            "box": box.tolist(), "overlap": overlap, "tiles": tiles}
    out = Path(out)
    path = out / TILES_FILE
    if path.exists():
        old = read_tiles(out)
        layout_of = [{k: v for k, v in t.items() if k not in RESULTS} for t in old["tiles"]]
        if (old["config"] != _plain(at_scale(config, scale).to_dict()) or old["seed"] != seed
                or layout_of != _plain(tiles)):
            raise ArtifactError(f"{path}: was written for another config, seed or layout; fit into a new --out "
                                "folder, or pass the same options")
    out.mkdir(parents=True, exist_ok=True)
    write_artifact(path, TILES_FORMAT, TILES_VERSION, at_scale(config, scale).to_dict(), spec)
    jobs = [(spec["dataset"], str(out / t["run"]), t["config"], spec["roads"], seed, scale, t["region"],
             f"tile {t['index'] + 1}/{len(tiles)}", progress) for t in tiles]
    done = [fit_tile(*job) for job in jobs] if ray is None else _on_ray(ray, jobs, address, progress)
    for t, d in zip(tiles, done, strict=True):
        t.update(d)
    write_artifact(path, TILES_FORMAT, TILES_VERSION, at_scale(config, scale).to_dict(), spec)  # with the results
    return spec


def _ray():
    """The ray module, or a ConfigError saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise ConfigError("--executor ray needs Ray: pip install 'nerfgym[rllib]' (or ray), or leave --executor "
                          "sequential") from e
    return ray


def _on_ray(ray, jobs: list[tuple], address: str | None, progress: bool) -> list[dict]:
    """Each job's :func:`fit_tile` as a Ray task of one CPU, on the cluster at ``address`` (None: a local one), with
    a progress bar of the tiles done (the tasks' own bars stay in their workers)."""
    from tqdm.auto import tqdm

    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, logging_level="warning")
    try:
        task = ray.remote(num_cpus=1)(fit_tile)
        refs = [task.remote(*job[:-1], False) for job in jobs]
        pending = list(refs)
        with tqdm(total=len(refs), desc="tiles on Ray", unit="tile", disable=not progress) as bar:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                bar.update(len(ready))
        return ray.get(refs)
    finally:
        if started:
            ray.shutdown()


def _plain(value):
    """``value`` as JSON gives it back (tuples as lists): what a tiles.json read compares against."""
    return json.loads(json.dumps(value))
