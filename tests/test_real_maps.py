"""Real OpenStreetMap extracts (tests/data/osm, ODbL): their lanes, and an env on a map's roads alone."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import shapely

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.ingest.network import MAX_TURN, map_roads, turns
from nerfgym.town.roads import PolylineLane, is_road_segment, lane_indices

MAPS = sorted(p for p in (Path(__file__).parent / "data" / "osm").iterdir() if p.suffix != ".md")


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    """Each committed map's network and notes, and a scene folder of its roads alone."""
    out = {}
    for osm in MAPS:
        folder = tmp_path_factory.mktemp(osm.name.split(".")[0])
        net, roads, notes = map_roads(osm, folder / "road_network.json")
        out[osm.name] = (net, roads, notes, folder)
    return out


def test_the_maps_are_four_cities_on_several_continents(maps):
    assert len(maps) >= 4
    centres = [r.frame for _, r, _, _ in maps.values()]
    assert len({(round(f.lat), round(f.lon)) for f in centres}) == len(centres)
    assert any(f.lat < 0 for f in centres) and any(f.lon < -30 for f in centres) and any(f.lon > 60 for f in centres)


def test_no_lane_of_any_map_folds_back_or_crosses_itself(maps):
    """Every lane of every map is a simple line; no road lane turns back or has a corner (a way's corner is one
    node: 655 road lanes of these maps turned more than 30 degrees at one before their corners were rounded, up
    to 144), and no connector turns back (a fork at an acute angle)."""
    for name, (net, _, _, _) in maps.items():
        for idx in lane_indices(net):
            lane = net.get_lane(idx)
            if not isinstance(lane, PolylineLane):
                continue
            assert shapely.LineString(lane.points).is_simple, (name, idx)
            if is_road_segment(idx) and len(lane.points) > 2:
                assert np.degrees(turns(lane.points).max()) <= 10.0 + 1e-6, (name, idx)
            if not is_road_segment(idx):
                start, end = lane.heading_at(0.0), lane.heading_at(lane.length)
                assert np.cos(end - start) >= np.cos(MAX_TURN) - 1e-9, (name, idx)


def test_closed_ways_are_split_into_roads_and_none_is_dropped(maps):
    notes = [n for _, _, ns, _ in maps.values() for n in ns]
    assert any(" is closed; split" in n for n in notes)
    assert not any("left out" in n for n in notes) and all("\n" not in n for n in notes)


@pytest.mark.slow
def test_an_env_on_a_maps_roads_alone_builds_and_drives_a_route_of_its_own(maps):
    """No route given: a long one through the map; the drivable surface costs the road, not the box."""
    net, _, _, folder = maps["krems.osm.gz"]
    env = gym.make("NerfCity-v0", scene=str(folder), renderer="flat")
    city = env.unwrapped
    assert city.config.car == "passenger" and city.route.length > 500
    assert city.scene.drivable.nbytes < 400e6  # 117 km of road; a dense raster of its 10 km box: 23 GB
    obs, _ = env.reset(seed=0)
    assert obs.shape == (city.config.height, city.config.width, 3)


def test_an_origin_off_the_map_or_swapped_is_refused(tmp_path):
    from nerfgym.errors import ConfigError
    from nerfgym.ingest.geo import LocalFrame

    monaco = next(p for p in MAPS if p.name.startswith("monaco"))  # about 43.73 N, 7.42 E
    for origin, message in ((LocalFrame(7.42, 43.73), "looks like LON,LAT"), (LocalFrame(44.5, 7.42), "off the map")):
        with pytest.raises(ConfigError, match=message):
            map_roads(monaco, tmp_path / "road_network.json", origin)
    assert not (tmp_path / "road_network.json").exists()


@pytest.mark.slow
def test_the_expert_drives_a_kilometre_of_a_city_among_traffic_without_an_intervention(maps):
    """A part of benchmarks/bench_city_drive.py (which drives 20 km over every map): the passenger car at 10 m/s
    on Sydney's streets among 20 other cars."""
    from nerfgym.agents.deploy import SafetyDriver, deploy
    from nerfgym.town.routes import tours

    net, _, _, folder = maps["sydney_cbd.osm.pbf"]
    routes = tours(net, 1000.0, shortest=200.0, seed=0)
    assert sum(r.length for r in routes) >= 1000.0
    for route in routes:
        r = deploy(None, tuple(route.name.split("->")), renderer="flat", scene=str(folder), speed=10.0, dt=0.1,
                   traffic=20, seed=0, safety=SafetyDriver(max_steps=int(4 * route.length) + 200))
        assert r["finished"] and r["interventions"] == 0 and r["collisions"] == 0, (route.name, r)
