"""Fit a field to an aerial dataset: one trainer for every backend, resumable, with a PSNR progress bar.

A run folder holds ``checkpoint.npz`` (the whole training state, its config and format version, and
what baking needs: see :mod:`nerfgym.field.run`), ``history.json`` (held-out PSNR against wall time)
and, once finished, ``metrics.json``.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from nerfgym.data.points import POINTS_FILE, SeenPoints
from nerfgym.data.transforms import load_transforms
from nerfgym.errors import ArtifactError
from nerfgym.field.backend import (
    CHECKPOINT,
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    checkpoint_scale,
    checkpoint_seed,
    make_backend,
    pixel_directions,
    read_checkpoint,
    render_image,
)
from nerfgym.field.config import FieldConfig
from nerfgym.field.metrics import psnr
from nerfgym.field.profile import StepProfile, timed
from nerfgym.field.rays import (
    PoseAdam,
    corrected_poses,
    estimate_border_colour,
    estimate_road_colour,
    road_prior_rays,
    street_prior_rays,
    world_rays,
)
from nerfgym.field.scene import scene_box, scene_scale, split
from nerfgym.field.tiles import TILES_FILE, TileRegion, read_tiles, stitch_into
from nerfgym.io import atomic_write_json, write_npz_artifact
from nerfgym.scale import at_scale, check_scale
from nerfgym.scene_folder import ROADS_FILE, SCENE_FILE
from nerfgym.town.roads import sample_lane_points


class Trainer:
    """Holds the dataset, the field, the pose corrections and the RNG; :meth:`run` trains."""

    def __init__(self, dataset: str | os.PathLike, out: str | os.PathLike, config: FieldConfig,
                 roads: str | os.PathLike | None = None, seed: int = 0, scale: float | None = None,
                 tile: TileRegion | None = None) -> None:
        """``seed``: of ray sampling, jitter and initialisation (kept in the checkpoint beside the config).
        ``scale``: the scene's (:mod:`nerfgym.scale`); None: the dataset's (:func:`scene_scale`). The options of
        ``config`` that follow the scale and were left None are resolved for it (``self.config``). ``tile``: fit
        that tile of the scene box alone (:mod:`nerfgym.field.tiles`), on the views and rays that see it."""
        from nerfgym.town.drivable import DrivableSurface
        from nerfgym.town.roads import load_road_network

        self.out, self.seed = Path(out), seed
        self.dataset_path = Path(dataset).resolve()
        self.ds = load_transforms(self.dataset_path)
        self.roads_path = Path(roads).resolve() if roads else self.ds.path.parent / ROADS_FILE
        self.scale = (scene_scale(self.ds, self.roads_path) if scale is None
                      else check_scale(scale, "Trainer: scale"))
        self.notes: list[str] = []  # what the fit chose that a person should know (nerfgym fit prints them)
        if config.road_prior and roads is None and not self.roads_path.exists():
            config = replace(config, road_prior=False)
            self.notes.append(f"no road network at {self.roads_path}: fitting without the road prior (--roads FILE "
                              "gives one)")
        self.config = config = at_scale(config, self.scale)
        self.camera = self.ds.camera(0)
        self.pose_refine = (bool(self.ds.metadata.get("pose_noise")) if config.pose_refine is None
                            else config.pose_refine)
        self.tile = tile
        self.box = scene_box(self.ds, self.scale) if tile is None else tile.box
        self.train_idx, self.held_idx = split(len(self.ds), config.holdout_every)
        self.rng = np.random.default_rng(seed)
        self.dirs_cam = pixel_directions(self.camera)
        self.road = load_road_network(self.roads_path) if config.road_prior else None
        self.points = (SeenPoints.load(self.ds.path.parent / POINTS_FILE, self.train_idx)
                       if config.points_prior_fraction > 0 and (self.ds.path.parent / POINTS_FILE).exists() else None)
        self.drivable = None if self.road is None or not config.road_prior_street else (  # 1 cm cells at scale 1
            DrivableSurface.for_scale(self.road, self.scale, tuple(self.box[0, :2])))
        # what a bake copies into the scene folder, kept in the checkpoint so that the run stands alone
        meta = self.ds.metadata
        self.town = meta.get("config", {}).get("town") if isinstance(meta, dict) else None
        self.road_network_json, self.scene_json = (
            p.read_bytes().decode() if p.exists() else None
            for p in (self.roads_path, self.roads_path.parent / SCENE_FILE))
        train_img = self.ds.images[self.train_idx]
        self.road_colour = (estimate_road_colour(self.road, train_img, self.ds.c2w[self.train_idx], self.camera,
                                                 np.random.default_rng([seed, 1]))
                            if self.road is not None else None)
        ground = (estimate_border_colour(scene_box(self.ds, self.scale), config.ground_band, train_img,
                                         self.ds.c2w[self.train_idx], self.camera, np.random.default_rng([seed, 2]))
                  if config.ground_band > 0 else None)
        if ground is None:  # no band asked for, or no view sees it: the median of every pixel
            ground = np.median(train_img.reshape(-1, 3), axis=0) / 255.0
        del train_img
        self.tile_rays: tuple[np.ndarray, np.ndarray] | None = None
        if tile is not None:  # only the views, pixels and prior points that see the tile
            kept, self.train_idx, self.held_idx, self.tile_rays = tile.rays(self.ds.c2w, self.train_idx,
                                                                            self.held_idx, self.dirs_cam)
            self.ds = self.ds.subset(kept)
            self.points = None if self.points is None else self.points.within(kept, tile.inside)
        self.images = self.ds.images.astype(np.float32) / 255.0
        self.field = make_backend(config, self.box, ground, seed, self.scale)
        self.poses = PoseAdam(np.zeros((len(self.ds), 6)), np.zeros((len(self.ds), 6)), np.zeros((len(self.ds), 6)))
        self.step, self.elapsed, self.eval_seconds = 0, 0.0, 0.0
        self.history: list[dict] = []
        self.profile: StepProfile | None = None  # set to time each part of a step (benchmarks/bench_field.py)

    # -- checkpoints -----------------------------------------------------------------------------------
    @classmethod
    def from_run(cls, run: str | os.PathLike) -> Trainer:
        """The trainer of a run folder, restored from its checkpoint and the dataset that names (which must
        be where it was)."""
        if (Path(run) / TILES_FILE).exists():  # a tiled fit: one trainer of the whole box, holding the tiles stitched
            spec = read_tiles(run)
            trainer = cls(spec["dataset"], run, FieldConfig.from_dict(spec["config"]), roads=spec["roads"],
                          seed=spec["seed"], scale=spec["scale"])
            trainer.step, trainer.elapsed = stitch_into(trainer.field, run, spec)
            return trainer
        header, _ = read_checkpoint(Path(run) / CHECKPOINT, arrays=False)
        tile = header.get("tile")
        trainer = cls(header["dataset"], run, FieldConfig.from_dict(header["config"]), roads=header.get("roads"),
                      seed=checkpoint_seed(header), scale=checkpoint_scale(header),
                      tile=None if tile is None else TileRegion.from_dict(tile))
        trainer.resume()
        return trainer

    def header(self) -> dict:
        """The checkpoint's JSON header: the training state, and what baking needs (:mod:`nerfgym.field.run`)."""
        return {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, "config": self.config.to_dict(),
                "scale": self.scale, "seed": self.seed, "dataset": str(self.dataset_path),
                "roads": str(self.roads_path), "step": self.step, "elapsed": self.elapsed,
                "eval_seconds": self.eval_seconds,
                "backend": type(self.field.backend).__name__, "box": self.box.tolist(),
                "background": [c.tolist() for c in self.field.background],
                "road_colour": None if self.road_colour is None else self.road_colour.tolist(),
                "town": self.town, "road_network_json": self.road_network_json, "scene_json": self.scene_json,
                "rng": self.rng.bit_generator.state, "history": self.history, "pose_t": self.poses.t,
                "tile": None if self.tile is None else self.tile.to_dict()}

    def save(self) -> None:
        arrays = {f"field/{k}": v for k, v in self.field.state().items()}
        arrays.update({"poses/x": self.poses.x, "poses/m": self.poses.m, "poses/v": self.poses.v})
        write_npz_artifact(self.out / CHECKPOINT, self.header(), arrays)
        atomic_write_json(self.out / "history.json", {"config": self.config.to_dict(), "scale": self.scale,
                                                      "history": self.history})

    def resume(self) -> bool:
        """Load ``out/checkpoint.npz`` if there is one. Returns whether it did."""
        path = self.out / CHECKPOINT
        if not path.exists():
            return False
        header, arrays = read_checkpoint(path)
        # the fields it predates at their defaults; lr: 0.1 before lr=0 meant "the backend's own", still so
        saved = at_scale(FieldConfig.from_dict(header["config"]), checkpoint_scale(header))
        if (replace(saved, lr=saved.lr or self.field.lr) != replace(self.config, lr=self.field.lr)
                or checkpoint_seed(header) != self.seed or checkpoint_scale(header) != self.scale):
            raise ArtifactError(f"{path}: was written with another config, seed or scene scale; fit into a new --out "
                                "folder, or pass the same options")
        self.field.load_state({k[6:]: v for k, v in arrays.items() if k.startswith("field/")})
        self.poses = PoseAdam(arrays["poses/x"], arrays["poses/m"], arrays["poses/v"], header["pose_t"])
        self.step, self.elapsed, self.history = header["step"], header["elapsed"], header["history"]
        self.eval_seconds = header["eval_seconds"]
        self.rng.bit_generator.state = header["rng"]
        return True

    # -- training --------------------------------------------------------------------------------------
    def current_poses(self) -> np.ndarray:
        """The dataset's poses with their corrections (the poses themselves while there are none)."""
        return corrected_poses(self.ds.c2w, self.poses.x) if self.poses.x.any() else self.ds.c2w

    def batch(self, images: np.ndarray | None = None, prior: bool = True):
        """A training batch: image rays (from ``images``, default the training set), then prior rays."""
        cfg, rng = self.config, self.rng
        n_pix = self.camera.width * self.camera.height
        if self.tile_rays is None:
            pool = self.train_idx if images is None else images
            img = pool[rng.integers(0, len(pool), cfg.batch_rays)]
            pix = rng.integers(0, n_pix, cfg.batch_rays)
        else:  # a tile's: its own pixels of its training views (of its held-out views for any other ``images``)
            pool = self.tile_rays[0 if images is None else 1]
            img, pix = np.divmod(pool[rng.integers(0, len(pool), cfg.batch_rays)], n_pix)
        poses = self.current_poses()
        o, d = world_rays(poses, img, self.dirs_cam[pix])
        n = len(img)
        # (origins, directions, colours, depths, colour weights, depth weights): the image rays', then the priors'
        parts = [(o, d, self.images.reshape(len(self.ds), -1, 3)[img, pix], np.zeros(n), np.ones(n), np.zeros(n))]
        if (prior and self.road is not None and self.road_colour is not None and cfg.road_prior_fraction > 0
                and self.step >= cfg.road_prior_warmup):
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

    def pose_lr(self) -> np.ndarray:
        """(6,) learning rates of (rotation vector, translation)."""
        return np.repeat([self.config.pose_lr, self.config.pose_lr_translation], 3)

    def pose_gradient(self, img: np.ndarray, d: np.ndarray, g_o: np.ndarray, g_d: np.ndarray) -> np.ndarray:
        """(N, 6) gradient of the pose corrections from the image rays' gradients (prior rays follow them)."""
        n = len(img)
        grad = np.zeros_like(self.poses.x)
        np.add.at(grad[:, :3], img, np.cross(d[:n], g_d[:n]))  # d/d(omega) of exp(omega) R d_cam
        np.add.at(grad[:, 3:], img, g_o[:n])
        return grad

    def align_holdout(self, steps: int = 1000) -> None:
        """Test-time pose alignment of the held-out views against the frozen field (as BARF evaluates)."""
        for k in range(steps):
            img, o, d, jitter, rgb, depth, w_rgb, w_depth = self.batch(self.held_idx, prior=False)
            g_o, g_d = self.field.ray_gradients(o, d, jitter, rgb, depth, w_rgb, w_depth)
            grad = self.pose_gradient(img, d, g_o, g_d)
            keep = self.poses.x[self.train_idx].copy()
            self.poses.step(grad, self.pose_lr() * (0.1 ** (k / steps)), self.config.betas)
            self.poses.x[self.train_idx] = keep

    def _profile_step(self) -> StepProfile | None:
        """The profile, told the stage this step runs in; None when off."""
        if self.profile is None:
            return None
        stage = getattr(self.field, "grid", None)
        self.profile.stage = "x".join(map(str, stage.shape[:3])) if stage is not None else self.config.backend
        self.profile.steps[self.profile.stage] += 1
        return self.profile

    def evaluate_holdout(self) -> float:
        poses = self.current_poses()
        scores = []
        for i in self.held_idx:
            rgb, _, _ = render_image(self.field, poses[i], self.camera)
            mask = None  # a tile's views are scored on the pixels of its core
            if self.tile_rays is not None:
                mask = np.zeros(rgb.shape[:2], bool)
                mask.reshape(-1)[self.tile_rays[1][self.tile_rays[1] // mask.size == i] % mask.size] = True
            scores.append(psnr(rgb, self.images[i], mask))
        return float(np.mean(scores)) if scores else float("nan")

    def run(self, progress: bool = True, stop_after: int | None = None, save: bool = True,
            desc: str = "fit") -> list[dict]:
        """Train until max_steps or max_minutes (or ``stop_after`` more steps); returns the history.

        Each history entry has the wall time ``seconds`` and ``train_seconds``, which leaves out the
        held-out evaluations themselves.
        """
        cfg = self.config
        bar = tqdm(total=cfg.max_steps, initial=self.step, desc=desc, unit="step", disable=not progress)
        last_ckpt = time.perf_counter()
        if self.profile is not None:
            self.field.profile = self.profile  # the field times its own parts
        t_start = time.perf_counter() - self.elapsed
        steps_here = 0
        while self.step < cfg.max_steps and self.elapsed < cfg.max_minutes * 60:
            if stop_after is not None and steps_here >= stop_after:
                break
            lr_scale = cfg.lr_final ** (self.step / cfg.max_steps)
            prof = self._profile_step()
            with timed(prof, "sampling"):
                img, o, d, jitter, rgb, depth, w_rgb, w_depth = self.batch()
            refine = self.pose_refine and self.step >= cfg.pose_warmup
            with timed(prof, "step"):
                pred, loss, g_o, g_d = self.field.train_step(o, d, jitter, rgb, depth, w_rgb, w_depth, lr_scale,
                                                             refine)
            if refine:
                with timed(prof, "poses"):
                    self.poses.step(self.pose_gradient(img, d, g_o, g_d), self.pose_lr() * lr_scale, cfg.betas)
                    self.poses.x[self.held_idx] = 0.0  # held-out views are aligned at evaluation, not trained on
            self.step += 1
            steps_here += 1
            self.elapsed = time.perf_counter() - t_start
            if self.step % cfg.eval_every == 0 or self.step == cfg.max_steps:
                with timed(prof, "evaluation"):
                    value = self.evaluate_holdout()
                self.history.append({"step": self.step, "seconds": round(self.elapsed, 2),
                                     "train_seconds": round(self.elapsed - self.eval_seconds, 2),
                                     "holdout_psnr": round(value, 3)})
                self.eval_seconds += time.perf_counter() - t_start - self.elapsed
                self.elapsed = time.perf_counter() - t_start
                bar.set_postfix(train_psnr=f"{psnr(pred[:len(img)], rgb[:len(img)]):.1f}",
                                holdout_psnr=f"{self.history[-1]['holdout_psnr']:.2f}")
            bar.update(1)
            if save and time.perf_counter() - last_ckpt > cfg.checkpoint_minutes * 60:
                self.save()
                last_ckpt = time.perf_counter()
        bar.close()
        if self.stopped_by_clock:
            warnings.warn(f"fit {self.out}: stopped by FieldConfig.max_minutes ({cfg.max_minutes:g} min) at step "
                          f"{self.step} of {cfg.max_steps}; another machine would fit another field", stacklevel=2)
        if save:
            self.save()
        return self.history

    @property
    def stopped_by_clock(self) -> bool:
        """The safety clock (``max_minutes``) ended the fit before its step budget."""
        return self.step < self.config.max_steps and self.elapsed >= self.config.max_minutes * 60
