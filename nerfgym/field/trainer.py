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

from nerfgym.data.transforms import load_transforms
from nerfgym.errors import ArtifactError
from nerfgym.field.backend import (
    CHECKPOINT,
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    checkpoint_scale,
    checkpoint_seed,
    make_backend,
    read_checkpoint,
    render_image,
)
from nerfgym.field.config import FieldConfig
from nerfgym.field.fit_data import FitData
from nerfgym.field.metrics import psnr
from nerfgym.field.profile import StepProfile, timed
from nerfgym.field.rays import PoseAdam, corrected_poses
from nerfgym.field.scene import scene_scale
from nerfgym.field.tiles import TILES_FILE, TileRegion, read_tiles, stitch_into
from nerfgym.io import atomic_write_json, write_npz_artifact
from nerfgym.scale import at_scale, check_scale
from nerfgym.scene_folder import ROADS_FILE


class Trainer:
    """Holds what the fit trains on (:class:`FitData`), the field, the pose corrections and the RNG; :meth:`run`
    trains."""

    def __init__(self, dataset: str | os.PathLike, out: str | os.PathLike, config: FieldConfig,
                 roads: str | os.PathLike | None = None, seed: int = 0, scale: float | None = None,
                 tile: TileRegion | None = None) -> None:
        """``seed``: of ray sampling, jitter and initialisation (kept in the checkpoint beside the config).
        ``scale``: the scene's (:mod:`nerfgym.scale`); None: the dataset's (:func:`scene_scale`). The options of
        ``config`` that follow the scale and were left None are resolved for it (``self.config``). ``tile``: fit
        that tile of the scene box alone (:mod:`nerfgym.field.tiles`), on the views and rays that see it."""
        self.out, self.seed = Path(out), seed
        self.dataset_path = Path(dataset).resolve()
        ds = load_transforms(self.dataset_path)
        self.roads_path = Path(roads).resolve() if roads else ds.path.parent / ROADS_FILE
        self.scale = (scene_scale(ds, self.roads_path) if scale is None
                      else check_scale(scale, "Trainer: scale"))
        self.notes: list[str] = []  # what the fit chose that a person should know (nerfgym fit prints them)
        if config.road_prior and roads is None and not self.roads_path.exists():
            config = replace(config, road_prior=False)
            self.notes.append(f"no road network at {self.roads_path}: fitting without the road prior (--roads FILE "
                              "gives one)")
        self.config = config = at_scale(config, self.scale)
        self.pose_refine = (bool(ds.metadata.get("pose_noise")) if config.pose_refine is None
                            else config.pose_refine)
        self.data = FitData(ds, self.roads_path, config, seed, self.scale, tile)
        self.rng = np.random.default_rng(seed)
        self.field = make_backend(config, self.data.box, self.data.ground, seed, self.scale)
        n = len(self.data.ds)
        self.poses = PoseAdam(np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6)))
        self.step, self.elapsed, self.eval_seconds = 0, 0.0, 0.0
        self.stopped_by_clock = False  # the clock (max_minutes) ended the last run() before max_steps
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
                "eval_seconds": self.eval_seconds, "stopped_by_clock": self.stopped_by_clock,
                "backend": type(self.field.backend).__name__, "box": self.data.box.tolist(),
                "background": [c.tolist() for c in self.field.background],
                "road_colour": None if self.data.road_colour is None else self.data.road_colour.tolist(),
                "town": self.data.town, "road_network_json": self.data.road_network_json,
                "scene_json": self.data.scene_json,
                "rng": self.rng.bit_generator.state, "history": self.history, "pose_t": self.poses.t,
                "tile": None if self.data.tile is None else self.data.tile.to_dict()}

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
        self.eval_seconds, self.stopped_by_clock = header["eval_seconds"], header.get("stopped_by_clock", False)
        self.rng.bit_generator.state = header["rng"]
        return True

    # -- training --------------------------------------------------------------------------------------
    def current_poses(self) -> np.ndarray:
        """The dataset's poses with their corrections (the poses themselves while there are none)."""
        c2w = self.data.ds.c2w
        return corrected_poses(c2w, self.poses.x) if self.poses.x.any() else c2w

    def batch(self, images: np.ndarray | None = None, prior: bool = True):
        """A training batch from the current poses (:meth:`FitData.batch`)."""
        return self.data.batch(self.rng, self.current_poses(), self.step, images, prior)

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
            img, o, d, jitter, rgb, depth, w_rgb, w_depth = self.batch(self.data.held_idx, prior=False)
            g_o, g_d = self.field.ray_gradients(o, d, jitter, rgb, depth, w_rgb, w_depth)
            grad = self.pose_gradient(img, d, g_o, g_d)
            keep = self.poses.x[self.data.train_idx].copy()
            self.poses.step(grad, self.pose_lr() * (0.1 ** (k / steps)), self.config.betas)
            self.poses.x[self.data.train_idx] = keep

    def _profile_step(self) -> StepProfile | None:
        """The profile, told the stage this step runs in; None when off."""
        if self.profile is None:
            return None
        stage = getattr(self.field, "grid", None)
        self.profile.stage = "x".join(map(str, stage.shape[:3])) if stage is not None else self.config.backend
        self.profile.steps[self.profile.stage] += 1
        return self.profile

    def evaluate_holdout(self) -> float:
        poses, data = self.current_poses(), self.data
        scores = [psnr(render_image(self.field, poses[i], data.camera)[0], data.images[i], data.scored_pixels(i))
                  for i in data.held_idx]
        return float(np.mean(scores)) if scores else float("nan")

    def run(self, progress: bool = True, stop_after: int | None = None, save: bool = True,
            desc: str = "fit") -> list[dict]:
        """Train until max_steps, or for at most max_minutes (or ``stop_after`` more steps); returns the history.
        The clock counts this call only: a fit it stopped resumes (:meth:`resume`) where it was.

        Each history entry has the wall time ``seconds`` and ``train_seconds``, which leaves out the
        held-out evaluations themselves.
        """
        cfg = self.config
        bar = tqdm(total=cfg.max_steps, initial=self.step, desc=desc, unit="step", disable=not progress)
        last_ckpt, save_seconds = time.perf_counter(), 0.0
        if self.profile is not None:
            self.field.profile = self.profile  # the field times its own parts
        t_start = time.perf_counter() - self.elapsed
        deadline = time.perf_counter() + cfg.max_minutes * 60
        steps_here, self.stopped_by_clock = 0, False
        while self.step < cfg.max_steps:
            if time.perf_counter() >= deadline:
                self.stopped_by_clock = True
                break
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
                    self.poses.x[self.data.held_idx] = 0.0  # held-out views are aligned at evaluation, not trained on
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
            # a checkpoint grows with the town: at most a fiftieth of the time goes to writing them
            if save and time.perf_counter() - last_ckpt > max(cfg.checkpoint_minutes * 60, 50 * save_seconds):
                begun = time.perf_counter()
                self.save()
                last_ckpt = time.perf_counter()
                save_seconds = last_ckpt - begun
        bar.close()
        if self.stopped_by_clock:
            warnings.warn(f"fit {self.out}: stopped by FieldConfig.max_minutes ({cfg.max_minutes:g} min) at step "
                          f"{self.step} of {cfg.max_steps}; another machine would fit another field", stacklevel=2)
        if save:
            self.save()
        return self.history
