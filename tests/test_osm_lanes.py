"""The lanes of a map: offset curves that never fold back, closed ways and roundabouts made drivable."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from nerfgym.ingest.geo import LocalFrame
from nerfgym.ingest.network import offset_lane, osm_road_network, round_corners, turns
from nerfgym.ingest.osm import read_osm, write_osm
from nerfgym.town.routes import Route

FRAME = LocalFrame(52.52, 13.405)


def folds(centre: np.ndarray, lane: np.ndarray) -> list[str]:
    """How ``lane`` fails to be a lane along ``centre``: it crosses itself, or turns back sharper than the centre
    line ever turns (a fold)."""
    wrong = [] if shapely.LineString(lane).is_simple else ["crosses itself"]
    if len(lane) > 2 and turns(lane).max() > turns(centre).max(initial=0.0) + 1e-6:
        wrong.append(f"turns by {np.degrees(turns(lane).max()):.0f} deg")
    return wrong


POLYLINES = st.lists(st.tuples(st.floats(-30, 30), st.floats(-30, 30)), min_size=2, max_size=8).map(
    lambda pts: np.array(pts, np.float64)).filter(
    lambda xy: (np.linalg.norm(np.diff(xy, axis=0), axis=1) > 0.05).all() and shapely.LineString(xy).is_simple
    and np.linalg.norm(xy[-1] - xy[0]) > 0.05 and turns(xy).max(initial=0.0) <= np.radians(170))
# a road piece joins two intersections (a closed way is split first); a way that doubles straight back on itself
# has no right side


@settings(max_examples=300, deadline=None)
@given(xy=POLYLINES, d=st.sampled_from([-5.25, -3.0, -1.5, 1.5, 3.0, 5.25]))
def test_an_offset_lane_never_folds_back_or_crosses_itself(xy, d):
    """Random polylines, short pieces and bends up to 170 degrees among them: the lane is a simple line that
    never turns sharper than its centre line."""
    lane = offset_lane(xy, d)
    assert len(lane) >= 2 and np.isfinite(lane).all()
    assert folds(xy, lane) == [], (xy.tolist(), d, lane.tolist())


@pytest.mark.parametrize("d", [1.5, -1.5])
def test_a_lane_beside_a_hairpin_narrower_than_its_offset_goes_round_it(d):
    """A bend tighter than the lanes are wide: the outer lane goes round it, and neither folds."""
    xy = np.array([[0.0, 0.0], [20.0, 0.0], [21.0, 1.0], [20.0, 2.0], [0.0, 2.0]])
    lane = offset_lane(xy, d)
    assert folds(xy, lane) == []
    if d > 0:  # the outer lane goes round the bend
        assert shapely.LineString(lane).length > 44


def _map(tmp_path, ways, nodes):
    path = tmp_path / "m.osm"
    write_osm(path, FRAME, {k: np.array(v, float) for k, v in nodes.items()}, ways)
    return read_osm(path, FRAME)


def test_a_closed_way_and_a_roundabout_are_split_into_drivable_roads(tmp_path):
    """A closed residential loop with one road in, and a one-way roundabout with two: every piece becomes a road
    (split at its middle node), the split is said in one line, and a route drives round each."""
    ring = {10 + k: (60 + 20 * np.cos(a), 20 * np.sin(a)) for k, a in enumerate(np.linspace(0, 2 * np.pi, 9)[:-1])}
    rb = {30 + k: (-60 + 15 * np.cos(a), 15 * np.sin(a)) for k, a in enumerate(np.linspace(0, 2 * np.pi, 13)[:-1])}
    nodes = {1: (-20.0, 0.0), 2: (40.0, 0.0), 3: (-60.0, -40.0), **ring, **rb}
    ring_ids, rb_ids = list(ring), list(rb)
    ways = [(1, [1, 2, ring_ids[4]], {"highway": "residential"}),  # in, to the loop's far node
            (2, ring_ids + ring_ids[:1], {"highway": "residential"}),  # closed
            (3, rb_ids + rb_ids[:1], {"highway": "primary", "junction": "roundabout"}),  # closed, one way
            (4, [1, rb_ids[0]], {"highway": "residential"}), (5, [3, rb_ids[9]], {"highway": "residential"})]
    notes: list[str] = []
    net = osm_road_network(_map(tmp_path, ways, nodes), notes=notes)
    assert "way 2 is closed; split at node 16" in notes and "way 3 is closed; split at node 40" in notes, notes
    # in, round the loop (no U-turn at its near node) and back to its far node
    loop = Route.build(net, ["1", "14", "10", "16", "14"])
    assert loop.length > 2 * np.pi * 20 * 0.9
    into = Route.build(net, ["1", str(rb_ids[0]), str(rb_ids[9]), "3"])  # round the roundabout, its way
    assert 15 * 2 * np.pi * 9 / 12 * 0.8 < into.length - 40


def test_a_ways_corner_becomes_an_arc_of_the_radius_its_pieces_allow():
    """A right angle in a way (one node) is a quarter circle of the radius, its ends where they were; where a
    piece is too short for it, the arc takes half of that piece."""
    corner = round_corners(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]]), 5.0)
    assert (corner[[0, -1]] == [[0, 0], [20, 20]]).all()
    assert np.degrees(turns(corner).max()) <= 10 + 1e-9
    arc = corner[1:-1]
    assert np.allclose(np.linalg.norm(arc - [15.0, 5.0], axis=1), 5.0)  # centred a radius inside the corner
    short = round_corners(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, -2.0]]), 5.0)  # right turn, 2 m piece
    assert np.allclose(short[1], [19.0, 0.0]) and np.allclose(short[-2], [20.0, -1.0])
    gentle = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 1.0]])  # under 10 degrees: as it was
    assert (round_corners(gentle, 5.0) == gentle).all()
