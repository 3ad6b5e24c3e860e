"""Shared fixtures: the default town and its renderer (built once), and a tiny capture on disk."""

from __future__ import annotations

import pytest

from nerfgym.capture import CaptureConfig, capture_town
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
