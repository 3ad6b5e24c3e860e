from dataclasses import replace

import numpy as np
import pytest

from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.town import SCENARIOS, Label, Town, TownConfig, build_town
from nerfgym.town.ground import build_ground


def test_houses_stand_on_grass_and_apart(town, renderer):
    ground = renderer.ground
    assert len(town.houses) >= 20
    for h in town.houses:
        xs, ys = np.meshgrid(np.linspace(h.x0, h.x1, 25), np.linspace(h.y0, h.y1, 25))
        labels = ground.label_at(np.stack([xs.ravel(), ys.ravel()], 1))
        assert (labels == Label.GRASS).all(), f"house {h} overlaps {set(labels.tolist())}"
    for i, a in enumerate(town.houses):
        for b in town.houses[i + 1:]:
            assert a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0, (a, b)
    for t in town.trees:
        assert not any(h.x0 <= t.x <= h.x1 and h.y0 <= t.y <= h.y1 for h in town.houses)


def test_ground_has_every_surface(renderer):
    present = set(np.unique(renderer.ground.labels).tolist())
    assert {Label.ROAD, Label.MARKING, Label.SIDEWALK, Label.GRASS} <= present


def test_scenarios_differ_only_in_houses():
    towns = [build_town(TownConfig(scenario=s)) for s in SCENARIOS]
    for t in towns[1:]:
        assert t.road.to_config() == towns[0].road.to_config()
        assert t.trees == towns[0].trees and t.poles == towns[0].poles and t.bounds == towns[0].bounds
        assert t.houses != towns[0].houses
    grounds = [build_ground(t) for t in towns[:2]]
    assert np.array_equal(grounds[0].labels, grounds[1].labels)
    assert np.array_equal(grounds[0].colours[0], grounds[1].colours[0])


def test_layout_is_deterministic():
    a, b = build_town(TownConfig(seed=3)), build_town(TownConfig(seed=3))
    assert a.houses == b.houses and a.trees == b.trees
    assert build_town(TownConfig(seed=4)).houses != a.houses


def test_scene_round_trip(tmp_path, town):
    town.save(tmp_path)
    loaded = Town.load(tmp_path)
    assert loaded.houses == town.houses and loaded.trees == town.trees and loaded.poles == town.poles
    assert loaded.config == town.config and loaded.bounds == town.bounds


def test_corrupt_scene(tmp_path, town):
    town.save(tmp_path)
    (tmp_path / "scene.json").write_text((tmp_path / "scene.json").read_text().replace('"x0"', '"xx"'))
    with pytest.raises(ArtifactError, match="scene.json"):
        Town.load(tmp_path)


@pytest.mark.parametrize("change", [{"scenario": 4}, {"grid": 2}, {"lane_width": -0.1}, {"block": 1.0}])
def test_bad_config(change):
    with pytest.raises(ConfigError):
        replace(TownConfig(), **change)
