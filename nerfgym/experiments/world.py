"""The world the experiments run in: reference towns with their captures, and fields fitted and baked."""

from __future__ import annotations

from pathlib import Path

from nerfgym.capture import CaptureConfig
from nerfgym.errors import NerfgymError
from nerfgym.field.config import FieldConfig


def make_town(folder: Path, scenario: int, seed: int, capture: CaptureConfig, scale: float = 1.0,
              car: str | None = None, quiet: bool = True) -> dict:
    """Build scenario ``scenario`` of the reference town of seed ``seed`` (the world's) at ``scale``, driven by
    ``car``, and capture it (aerial and ground) into ``folder``."""
    from nerfgym.capture import capture_town
    from nerfgym.town import TownConfig

    town = TownConfig(seed=seed, scenario=scenario, scale=scale, car=car)
    times = capture_town(folder, town, capture, progress=not quiet, export_mesh=False)
    return {"folder": str(folder), "seconds": times}


def fit_and_bake(dataset: Path, run: Path, scene: Path, fit: FieldConfig, seed: int, quiet: bool = True,
                 roads: str | Path | None = None, fresh: bool = False) -> dict:
    """Fit a field to ``dataset`` with ``seed`` into ``run`` (resuming its checkpoint, unless ``fresh``), evaluate
    it, bake it into ``scene``."""
    from nerfgym.bake import bake_run
    from nerfgym.field.backend import CHECKPOINT
    from nerfgym.field.evaluate import evaluate
    from nerfgym.field.trainer import Trainer

    trainer = Trainer(dataset, run, fit, roads=roads, seed=seed)
    if fresh:
        (Path(run) / CHECKPOINT).unlink(missing_ok=True)
    trainer.resume()
    trainer.run(progress=not quiet)
    if trainer.stopped_by_clock:  # its field would depend on this machine's speed: not a result to cache
        raise NerfgymError(f"fit {run}: stopped by FieldConfig.max_minutes ({fit.max_minutes:g} min) at step "
                           f"{trainer.step} of {fit.max_steps}; rerun the same command to resume it from its "
                           "checkpoint")
    metrics = evaluate(run, trainer=trainer, n_street=10)
    bake_run(run, scene)
    return {"run": str(run), "scene": str(scene), "steps": trainer.step, "metrics": metrics}
