"""Shared fixtures: the default town and its renderer (built once), tiny captures on disk, a tiny fit."""

from __future__ import annotations

import pytest

from nerfgym.capture import CaptureConfig, capture_town
from nerfgym.field.config import FieldConfig
from nerfgym.field.trainer import Trainer
from nerfgym.render.reference import ReferenceRenderer
from nerfgym.town import TownConfig, build_town

TINY_CAPTURE = CaptureConfig(aerial_width=32, aerial_height=24, lawnmower=2, orbit=2,
                             ground_images=3, ground_width=16, ground_height=12)


@pytest.fixture(scope="session")
def town():
    return build_town(TownConfig())


@pytest.fixture(scope="session")
def renderer(town):
    return ReferenceRenderer(town)


@pytest.fixture(scope="session")
def tiny_config():
    return TINY_CAPTURE


@pytest.fixture(scope="session")
def tiny_capture(tmp_path_factory):
    """A whole `nerfgym town` output folder at thumbnail size (default town, 6 aerial, 3 ground images)."""
    out = tmp_path_factory.mktemp("town")
    capture_town(out, TownConfig(), TINY_CAPTURE, progress=False, export_mesh=False)
    return out


TINY_FIT = FieldConfig(backend="voxel", max_steps=160, batch_rays=1024, resolution=96, coarse_stages=1,
                       upsample_steps=(60,), eval_every=80, holdout_every=8, lr_final=0.3)


@pytest.fixture(scope="session")
def tiny_aerial(tmp_path_factory):
    """8 aerial images at 32x24 (4 lawnmower + 4 orbit) and 12 street views of the default town."""
    out = tmp_path_factory.mktemp("fit_town")
    cfg = CaptureConfig(aerial_width=32, aerial_height=24, lawnmower=2, orbit=6, ground_images=12,
                        ground_width=32, ground_height=24)
    capture_town(out, TownConfig(), cfg, progress=False, export_mesh=False)
    return out


@pytest.fixture(scope="session")
def tiny_run(tiny_aerial, tmp_path_factory):
    """A tiny real fit of ``tiny_aerial``: (run folder, trainer)."""
    run = tmp_path_factory.mktemp("run")
    trainer = Trainer(tiny_aerial / "aerial", run, TINY_FIT)
    trainer.run(progress=False)
    return run, trainer
