"""What a fit trains on: the aerial views (a tile's alone), their split, the priors' sources, and the batches drawn
from them. The :class:`~nerfgym.field.trainer.Trainer` holds one and owns the rest (the field, the pose
corrections, the RNG, the checkpoints)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nerfgym.data.points import POINTS_FILE, SeenPoints
from nerfgym.data.transforms import Dataset
from nerfgym.field.backend import pixel_directions
from nerfgym.field.config import FieldConfig
from nerfgym.field.rays import (
    estimate_border_colour,
    estimate_road_colour,
    road_prior_rays,
    street_prior_rays,
    world_rays,
)
from nerfgym.field.scene import scene_box, split
from nerfgym.field.tiles import TileRegion
from nerfgym.scene_folder import SCENE_FILE
from nerfgym.town.roads import sample_lane_points


class FitData:
    """The views, pixels and priors of one fit (``config`` resolved for the scene's ``scale``)."""

    def __init__(self, ds: Dataset, roads_path: Path, config: FieldConfig, seed: int, scale: float,
                 tile: TileRegion | None = None) -> None:
        """``tile``: keep only the views, pixels and prior rays that see it (:meth:`TileRegion.rays`)."""
        from nerfgym.town.drivable import DrivableSurface
        from nerfgym.town.roads import load_road_network

        self.config, self.tile = config, tile
        self.camera = ds.camera(0)
        whole = scene_box(ds, scale)
        self.box = whole if tile is None else tile.box
        self.train_idx, self.held_idx = split(len(ds), config.holdout_every)
        self.dirs_cam = pixel_directions(self.camera)
        self.road = load_road_network(roads_path) if config.road_prior else None
        self.points = (SeenPoints.load(ds.path.parent / POINTS_FILE, self.train_idx)
                       if config.points_prior_fraction > 0 and (ds.path.parent / POINTS_FILE).exists() else None)
        self.drivable = None if self.road is None or not config.road_prior_street else (  # 1 cm cells at scale 1
            DrivableSurface.for_scale(self.road, scale, tuple(self.box[0, :2])))
        # what a bake copies into the scene folder, kept in the checkpoint so that the run stands alone
        meta = ds.metadata
        self.town = meta.get("config", {}).get("town") if isinstance(meta, dict) else None
        self.road_network_json, self.scene_json = (
            p.read_bytes().decode() if p.exists() else None for p in (roads_path, roads_path.parent / SCENE_FILE))
        train_img = ds.images[self.train_idx]
        self.road_colour = (estimate_road_colour(self.road, train_img, ds.c2w[self.train_idx], self.camera,
                                                 np.random.default_rng([seed, 1]))
                            if self.road is not None else None)
        ground = (estimate_border_colour(whole, config.ground_band, train_img, ds.c2w[self.train_idx],
                                         self.camera, np.random.default_rng([seed, 2]))
                  if config.ground_band > 0 else None)
        # no band asked for, or no view sees it: the median of every pixel
        self.ground = np.median(train_img.reshape(-1, 3), axis=0) / 255.0 if ground is None else ground
        del train_img
        self.tile_rays: tuple[np.ndarray, np.ndarray] | None = None
        if tile is not None:
            kept, self.train_idx, self.held_idx, self.tile_rays = tile.rays(ds.c2w, self.train_idx, self.held_idx,
                                                                            self.dirs_cam)
            ds = ds.subset(kept)
            self.points = None if self.points is None else self.points.within(kept, tile.inside)
        self.ds = ds
        self.images = ds.images.astype(np.float32) / 255.0

    def batch(self, rng: np.random.Generator, poses: np.ndarray, step: int, images: np.ndarray | None = None,
              prior: bool = True):
        """A training batch seen from ``poses`` (the views', corrected) at ``step``: image rays (from ``images``,
        default the training set), then prior rays. Returns (images, origins, directions, jitter, colours, depths,
        colour weights, depth weights)."""
        cfg = self.config
        n_pix = self.camera.width * self.camera.height
        if self.tile_rays is None:
            pool = self.train_idx if images is None else images
            img = pool[rng.integers(0, len(pool), cfg.batch_rays)]
            pix = rng.integers(0, n_pix, cfg.batch_rays)
        else:  # a tile's: its own pixels of its training views (of its held-out views for any other ``images``)
            pool = self.tile_rays[0 if images is None else 1]
            img, pix = np.divmod(pool[rng.integers(0, len(pool), cfg.batch_rays)], n_pix)
        o, d = world_rays(poses, img, self.dirs_cam[pix])
        n = len(img)
        # (origins, directions, colours, depths, colour weights, depth weights): the image rays', then the priors'
        parts = [(o, d, self.images.reshape(len(self.ds), -1, 3)[img, pix], np.zeros(n), np.ones(n), np.zeros(n))]
        if (prior and self.road is not None and self.road_colour is not None and cfg.road_prior_fraction > 0
                and step >= cfg.road_prior_warmup):
            n = max(1, int(cfg.batch_rays * cfg.road_prior_fraction))
            # sample_road_points' draws, with the lanes' headings
            points, heading = sample_lane_points(self.road, n, rng, lateral_share=1.0)
            po, pd, pdepth = road_prior_rays(points, cfg.road_height)
            k = int(round(n * cfg.road_prior_street))
            if k and self.drivable is not None:
                po[:k], pd[:k], pdepth[:k] = street_prior_rays(points[:k], heading[:k], cfg.road_prior_street_height,
                                                               rng, self.drivable)
            keep = slice(None) if self.tile is None else self.tile.inside(points)  # a tile's: those in its box
            parts.append((po[keep], pd[keep], np.tile(self.road_colour, (n, 1))[keep], pdepth[keep],
                          np.full(n, cfg.road_prior_weight)[keep], np.full(n, cfg.road_prior_depth_weight)[keep]))
        if prior and self.points is not None:
            n = max(1, int(cfg.batch_rays * cfg.points_prior_fraction))
            pair = rng.integers(0, len(self.points.frame), n)
            eye = poses[self.points.frame[pair], :3, 3]
            ray = self.points.xyz[self.points.point[pair]] - eye
            dist = np.linalg.norm(ray, axis=1)
            parts.append((eye, ray / dist[:, None], self.points.rgb[self.points.point[pair]], dist,
                          np.full(n, cfg.points_prior_weight), np.full(n, cfg.points_prior_depth_weight)))
        o, d, rgb, depth, w_rgb, w_depth = (np.concatenate(column) for column in zip(*parts, strict=True))
        return img, o, d, rng.uniform(0, 1, len(o)), rgb.astype(np.float64), depth, w_rgb, w_depth

    def scored_pixels(self, i: int) -> np.ndarray | None:
        """(H, W) bool: the pixels of held-out view ``i`` that a held-out PSNR scores (a tile's: those of its core);
        None: all."""
        if self.tile_rays is None:
            return None
        mask = np.zeros((self.camera.height, self.camera.width), bool)
        held = self.tile_rays[1]
        mask.reshape(-1)[held[held // mask.size == i] % mask.size] = True
        return mask
