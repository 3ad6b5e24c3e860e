import json

import networkx as nx
import numpy as np
import pytest

from nerfgym.errors import ArtifactError
from nerfgym.town import TownConfig
from nerfgym.town.roads import build_road_network, lane_indices, load_road_network, local_coordinates, save_road_network


def lane_graph(net):
    g = nx.DiGraph()
    for u, v, k in lane_indices(net):
        g.add_node((u, v, k))
        for w in net.graph.get(v, {}):
            g.add_edge((u, v, k), (v, w, 0))
    return g


@pytest.mark.parametrize("grid", [3, 4, 5])
def test_every_lane_reaches_every_other(grid):
    g = lane_graph(build_road_network(TownConfig(grid=grid)))
    assert g.number_of_nodes() > 0
    assert nx.is_strongly_connected(g)


def test_lanes_join_without_gaps_or_kinks(town):
    net = town.road
    for u, v, k in lane_indices(net):
        lane = net.get_lane((u, v, k))
        for w in net.graph[v]:
            nxt = net.get_lane((v, w, 0))
            assert np.linalg.norm(lane.position(lane.length, 0) - nxt.position(0, 0)) < 1e-9
            dh = (lane.heading_at(lane.length) - nxt.heading_at(0) + np.pi) % (2 * np.pi) - np.pi
            assert abs(dh) < 1e-9


def test_traffic_keeps_right(town):
    lane = town.road.get_lane(("0,0>1,0:o", "0,0>1,0:i", 0))  # eastbound
    assert lane.position(0.5, 0)[1] < 0  # right of the road's centre line (y = 0) is south


def test_vectorised_local_coordinates_match_highway_env(town):
    rng = np.random.default_rng(0)
    for idx in lane_indices(town.road):
        lane = town.road.get_lane(idx)
        pts = np.array([lane.position(s, lat) for s, lat in rng.uniform([0, -0.2], [lane.length, 0.2], (5, 2))])
        s, lat = local_coordinates(lane, pts)
        ref = np.array([lane.local_coordinates(p) for p in pts])
        assert np.allclose(np.stack([s, lat], 1), ref)


def test_json_round_trip(tmp_path, town):
    save_road_network(tmp_path / "roads.json", town.road, {"seed": 0})
    loaded = load_road_network(tmp_path / "roads.json")
    assert loaded.to_config() == json.loads(json.dumps(town.road.to_config()))
    assert lane_indices(loaded) == lane_indices(town.road)


def test_bad_road_files(tmp_path, town):
    path = tmp_path / "roads.json"
    save_road_network(path, town.road, {})
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(ArtifactError, match="truncated or corrupt"):
        load_road_network(path)
    path.write_text(text.replace('"format_version": 1', '"format_version": 99'))
    with pytest.raises(ArtifactError, match="format_version"):
        load_road_network(path)
    path.write_text(text.replace("StraightLane", "NoSuchLane"))
    with pytest.raises(ArtifactError, match="graph"):
        load_road_network(path)


def test_projecting_onto_a_route_finds_its_nearest_point_first_along_it():
    """Without a hint, the k-d tree gives the brute-force argmin over every centre-line point, ties (where the route
    passes a place twice) going to the first along the route."""
    import gymnasium as gym

    import nerfgym  # noqa: F401

    for name in ("loop", "zigzag"):
        route = gym.make("NerfCity-v0", renderer="flat", route=name).unwrapped.route
        xy = np.vstack([route.xy[::5] + np.random.default_rng(0).normal(0, 0.05, (len(route.xy[::5]), 2)), route.xy])
        idx, lateral = route.project(xy)
        brute = ((xy[:, None] - route.xy[None]) ** 2).sum(-1).argmin(1)
        assert (idx == brute).all(), name
