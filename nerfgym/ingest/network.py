"""The road network of an OpenStreetMap file's drivable ways (:func:`osm_road_network`, ``nerfgym roads``).

Built as the reference town's roads are (:mod:`nerfgym.town.roads`):

* a way is cut at every node it shares with another way (or itself) and at its ends: those nodes are the
  intersections, named by their OSM id. A piece that would join a node to itself (a closed way, a roundabout
  with one road in) or two nodes a second time is split at its middle node, which becomes an intersection too;
* each piece between intersections a and b is one road: its lanes a->b lie right of the way's centre line,
  b->a left of it (right-hand traffic; a one-way road's lanes are centred on it), lane 0 the innermost. A road
  starts a clearance away from each intersection (the wider road's half width plus the kerb radius) and runs
  along the way's polyline, each lane its offset curve (shapely's, which drops the loops an offset makes where
  a bend is tighter than the offset), and a corner of the way (one node) is a circular arc of the road's half
  width plus the kerb radius (:func:`round_corners`);
* inside an intersection, connector lanes join every arriving lane to the leaving roads (no U-turns, nor turns
  sharper than :data:`MAX_TURN`): straight where the two line up, else a cubic Bezier that is the circular arc
  where the geometry allows one.

The node names ``a>b:o`` / ``a>b:i`` are those of :mod:`nerfgym.town.roads`, so routes are lists of OSM node
ids, and :func:`nerfgym.town.routes.lanes_through` finds the shortest path between two that no road joins.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from highway_env.road.lane import AbstractLane, LineType, StraightLane
from highway_env.road.road import RoadNetwork

from nerfgym.errors import ConfigError
from nerfgym.ingest.geo import LocalFrame
from nerfgym.ingest.osm import OsmRoads, OsmWay, intersection_name_of, read_osm, way_lanes
from nerfgym.town.roads import PolylineLane, save_road_network

KERB_RATIO = 2 / 3
"""Kerb radius at intersections over the lane width, by default (the reference town's 0.3 m over 0.45 m)."""
MAX_TURN = np.radians(150.0)
"""Sharpest turn [rad] a connector makes; one sharper is a turn back (a car cannot make it in its lane)."""
MITRE_LIMIT = 2.0
"""Longest mitred corner of an offset lane, in offsets; a sharper corner is bevelled."""


@dataclass
class _Road:
    a: str
    b: str
    xy: np.ndarray  # the way's centre line from a to b
    fwd: int
    bwd: int
    width: float  # of one lane

    @property
    def half_width(self) -> float:
        return self.width * (max(self.fwd, self.bwd) if self.fwd and self.bwd else (self.fwd + self.bwd) / 2)


def osm_road_network(roads: OsmRoads, corner_radius: float | None = None, lane_width: float | None = None,
                     notes: list[str] | None = None) -> RoadNetwork:
    """The road network of :func:`~nerfgym.ingest.osm.read_osm`'s ways. ``corner_radius`` [m]: the kerb radius at
    intersections (default: :data:`KERB_RATIO` of the lane width); ``lane_width`` [m]: instead of
    :data:`~nerfgym.ingest.osm.LANE_WIDTH` where a way has no ``width``. What was split or left out is appended
    to ``notes``, one line each ("way 25 is closed; split at node 7")."""
    for name, value in (("corner_radius", corner_radius), ("lane_width", lane_width)):
        if value is not None and not (value > 0 or name == "corner_radius" and value == 0):
            raise ConfigError(f"osm_road_network: {name} must be > 0 [m], got {value}")
    notes = [] if notes is None else notes
    pieces = _pieces(roads.ways, lane_width, notes)
    degree: dict[str, list[_Road]] = {}
    for road in pieces.values():
        degree.setdefault(road.a, []).append(road)
        degree.setdefault(road.b, []).append(road)
    clearance = {n: 0.0 if len(rs) < 2 else max(r.half_width + (corner_radius if corner_radius is not None
                                                                   else KERB_RATIO * r.width) for r in rs)
                 for n, rs in degree.items()}
    net = RoadNetwork()
    ends: dict[tuple[str, str], list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = {}  # per lane:
    # its start and heading there, its end and heading there
    for road in pieces.values():
        length = _length(road.xy)
        s0, s1 = clearance[road.a], clearance[road.b]
        if s0 + s1 > 0.8 * length:  # intersections closer than their clearances: keep a fifth of the road
            s0, s1 = (0.8 * length * s / (s0 + s1) for s in (s0, s1))
        kerb = corner_radius if corner_radius is not None else KERB_RATIO * road.width
        centre = _cut(round_corners(road.xy, road.half_width + kerb), s0, s1)
        for a, b, n, line in ((road.a, road.b, road.fwd, centre), (road.b, road.a, road.bwd, centre[::-1])):
            lanes = []
            for k in range(n):
                off = (k + 0.5) * road.width if road.fwd and road.bwd else (k + 0.5 - n / 2) * road.width
                pts = offset_lane(line, off)
                types = [LineType.CONTINUOUS_LINE if k == 0 else LineType.STRIPED,
                         LineType.STRIPED if k < n - 1 else LineType.CONTINUOUS_LINE]
                net.add_lane(f"{a}>{b}:o", f"{a}>{b}:i", _lane(pts, road.width, types))
                lanes.append((pts[0], _unit(pts[1] - pts[0]), pts[-1], _unit(pts[-1] - pts[-2])))
            if lanes:
                ends[(a, b)] = lanes
    leaving_from: dict[str, list[tuple[str, list]]] = {}
    for (a, c), lanes in ends.items():
        leaving_from.setdefault(a, []).append((c, lanes))
    for (a, b), arriving in ends.items():
        width = pieces[(min(a, b), max(a, b))].width
        for c, leaving in leaving_from.get(b, []):
            if c == a:
                continue  # no U-turns
            turn = []
            for k, (_, _, p, d) in enumerate(arriving):
                q, e, _, _ = leaving[min(k, len(leaving) - 1)]
                turn.append(_connector(p, d, q, e, width))
            if any(np.cos(lane.heading_at(lane.length) - lane.heading_at(0.0)) < np.cos(MAX_TURN) for lane in turn):
                continue  # nor a turn back as sharp (a fork at an acute angle)
            for lane in turn:
                net.add_lane(f"{a}>{b}:i", f"{b}>{c}:o", lane)
    return net


def map_roads(osm: str | os.PathLike, out: str | os.PathLike | None = None, origin: LocalFrame | None = None,
              corner_radius: float | None = None, lane_width: float | None = None
              ) -> tuple[RoadNetwork, OsmRoads, list[str]]:
    """Read an OSM file and build its road network; write it as ``out`` (a road_network.json: its folder is a
    scene of just its roads, which the env drives with ``renderer="flat"``) unless None (:func:`save_map`).
    Returns the network, what was read and the notes of :func:`osm_road_network`."""
    roads = read_osm(osm, origin)
    notes: list[str] = []
    net = osm_road_network(roads, corner_radius=corner_radius, lane_width=lane_width, notes=notes)
    if out is not None:
        save_map(out, net, roads, corner_radius, lane_width)
    return net, roads, notes


def save_map(out: str | os.PathLike, net: RoadNetwork, roads: OsmRoads, corner_radius: float | None = None,
             lane_width: float | None = None) -> None:
    """Write a map's road network as ``out``, with where it came from and the options it was built with."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_road_network(out, net, {"source": str(roads.path), "origin": roads.frame.to_dict(),
                                 "corner_radius": corner_radius, "lane_width": lane_width})


def _pieces(ways: list[OsmWay], lane_width: float | None, notes: list[str]) -> dict[tuple[str, str], _Road]:
    """The roads between intersections, keyed by their two ends (sorted)."""
    uses: dict[int, int] = {}
    for way in ways:
        for n in set(way.nodes):
            uses[n] = uses.get(n, 0) + 1
    pieces: dict[tuple[str, str], _Road] = {}
    for way in ways:
        keep = [0] + [k for k in range(1, len(way.nodes)) if way.nodes[k] != way.nodes[k - 1]]
        nodes, xy = [way.nodes[k] for k in keep], way.xy[keep]
        repeats = {n for n in nodes if nodes.count(n) > 1}
        cuts = [0] + [k for k in range(1, len(nodes) - 1) if uses[nodes[k]] > 1 or nodes[k] in repeats] + [
            len(nodes) - 1]
        fwd, bwd, w = way_lanes(way.tags, lane_width)
        todo = list(zip(cuts[:-1], cuts[1:], strict=True))
        while todo:
            k0, k1 = todo.pop(0)
            a, b = intersection_name_of(nodes[k0]), intersection_name_of(nodes[k1])
            key = (min(a, b), max(a, b))
            if a != b and key not in pieces:
                pieces[key] = _Road(a, b, xy[k0:k1 + 1], fwd, bwd, w)
                continue
            why = (f"way {way.id} is closed" if nodes[0] == nodes[-1] else f"way {way.id} loops back to node {a}"
                   if a == b else f"way {way.id} joins nodes {a} and {b} a second time")
            if k1 - k0 < 2:  # a straight piece: split at a point of its own half way
                mid_name = f"{way.id}.{len(notes)}"
                half = (xy[k0] + xy[k1]) / 2
                notes.append(f"{why}; split half way, at a new intersection {mid_name}")
                for u, v, line in ((a, mid_name, [xy[k0], half]), (mid_name, b, [half, xy[k1]])):
                    pieces[(min(u, v), max(u, v))] = _Road(u, v, np.array(line), fwd, bwd, w)
                continue
            s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy[k0:k1 + 1], axis=0), axis=1))])
            mid = k0 + 1 + int(np.argmin(np.abs(s[1:-1] - s[-1] / 2)))  # the inner node nearest half way
            notes.append(f"{why}; split at node {nodes[mid]}")
            todo[:0] = [(k0, mid), (mid, k1)]
    return pieces


def offset_lane(xy: np.ndarray, d: float) -> np.ndarray:
    """The polyline xy (M, 2) moved d [m] to the right of its direction (left for d < 0), as shapely's offset
    curve: mitred corners up to :data:`MITRE_LIMIT`, no loop where a bend is tighter than ``d``, and no hook
    sharper than the road's sharpest bend where a loop was cut off. A piece all bend and shorter than its
    offset, of which nothing is left: its chord, moved."""
    import shapely

    xy = np.asarray(xy, np.float64)
    if d == 0:
        return xy
    curve = shapely.offset_curve(shapely.LineString(xy), -d, join_style="mitre", mitre_limit=MITRE_LIMIT)
    if curve.geom_type == "MultiLineString":
        curve = shapely.line_merge(curve)
    parts = [p for p in shapely.get_parts(curve) if p.geom_type == "LineString" and p.length > 0]
    out = np.asarray(max(parts, key=lambda p: p.length).coords, np.float64) if parts else np.zeros((0, 2))
    sharpest = turns(xy).max(initial=0.0) + 1e-6
    while len(out) > 2:
        out = _distinct(out)
        bad = np.flatnonzero(turns(out) > sharpest) + 1 if len(out) > 2 else np.zeros(0, int)
        if not len(bad):
            break
        k = int(bad[0])
        out = np.delete(out, k + 1 if k == len(out) - 2 else k, axis=0)  # at the end: drop the hook's tip
    if len(out) < 2 or not shapely.LineString(out).is_simple:
        chord = _unit(xy[-1] - xy[0])
        out = xy[[0, -1]] + d * np.array([chord[1], -chord[0]])
    return out


def round_corners(xy: np.ndarray, radius: float, sharp: float = np.radians(10.0)) -> np.ndarray:
    """The polyline xy (M, 2) with each inner vertex turning more than ``sharp`` [rad] replaced by a circular arc of
    ``radius`` [m] (smaller where the two segments are too short for it: each gives at most half its length), so
    that a lane's heading never jumps (a way's corners are single nodes; a car cannot turn on the spot).
    Its ends stay where they are."""
    xy = _distinct(np.asarray(xy, np.float64))
    if len(xy) < 3:
        return xy
    seg = np.diff(xy, axis=0)
    length = np.linalg.norm(seg, axis=1)
    d = seg / length[:, None]
    out = [xy[:1]]
    for k in range(1, len(xy) - 1):
        a, b = d[k - 1], d[k]
        theta = float(np.arccos(np.clip(a @ b, -1.0, 1.0)))
        if theta <= sharp:
            out.append(xy[k:k + 1])
            continue
        cut = min(radius * np.tan(theta / 2), length[k - 1] / 2, length[k] / 2)  # from the vertex to the arc's ends
        r = cut / np.tan(theta / 2)
        side = np.sign(a[0] * b[1] - a[1] * b[0])  # +1: a left turn
        start = xy[k] - cut * a
        centre = start + side * r * np.array([-a[1], a[0]])
        phi0 = np.arctan2(*(start - centre)[::-1])
        phi = phi0 + side * np.linspace(0.0, theta, max(2, int(np.ceil(theta / sharp))) + 1)
        out.append(centre + r * np.column_stack([np.cos(phi), np.sin(phi)]))
    out.append(xy[-1:])
    return _distinct(np.concatenate(out))


def turns(xy: np.ndarray) -> np.ndarray:
    """The turn [rad] at each inner vertex of a polyline (M, 2), M - 2 of them."""
    seg = np.diff(xy, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    return np.arccos(np.clip(np.einsum("mk,mk->m", seg[:-1], seg[1:]), -1.0, 1.0))


def _cut(xy: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """The polyline xy (M, 2) without its first s0 and last s1 metres."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    a, b = s0, s[-1] - s1
    inner = (s > a) & (s < b)
    ends = [np.array([np.interp(v, s, xy[:, 0]), np.interp(v, s, xy[:, 1])]) for v in (a, b)]
    return np.vstack([ends[0], xy[inner], ends[1]])


def _lane(points: np.ndarray, width: float, line_types: list) -> AbstractLane:
    if len(points) == 2:
        return StraightLane(points[0], points[1], width, line_types)
    return PolylineLane(points, width, line_types)


def _connector(p: np.ndarray, d: np.ndarray, q: np.ndarray, e: np.ndarray, width: float) -> AbstractLane:
    """A lane from p heading d to q heading e: straight if they line up, else a cubic Bezier whose handles make
    it the circular arc when p and q are as far from the corner where their headings meet."""
    chord = q - p
    length = float(np.linalg.norm(chord))
    theta = float(np.arccos(np.clip(d @ e, -1.0, 1.0)))
    none = [LineType.NONE, LineType.NONE]
    if theta < 1e-3 and abs(d[0] * chord[1] - d[1] * chord[0]) < 1e-3 * max(length, 1e-9):
        return StraightLane(p, q, width, none)
    if theta < 1e-3 or theta > np.pi - 1e-3:  # parallel: a lane change or a turn back
        h = length / 3
    else:
        h = 4 / 3 * np.tan(theta / 4) * length / (2 * np.sin(theta / 2))
    t = np.linspace(0.0, 1.0, 25)[:, None]
    c1, c2 = p + h * d, q - h * e
    pts = (1 - t) ** 3 * p + 3 * (1 - t) ** 2 * t * c1 + 3 * (1 - t) * t ** 2 * c2 + t ** 3 * q
    return PolylineLane(pts, width, none)


def _distinct(xy: np.ndarray) -> np.ndarray:
    """The polyline xy (M, 2) without points that repeat the one before."""
    return xy[np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9])]


def _length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)
