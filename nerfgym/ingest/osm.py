"""Roads from OpenStreetMap: an OSM export (XML or PBF) -> highway-env's road network (``nerfgym roads --osm``).

Read with osmium: the ways tagged ``highway`` = a drivable class (:data:`DRIVABLE`), their ``lanes``,
``lanes:forward``, ``lanes:backward``, ``oneway`` and ``width`` [m], and their nodes' positions, projected to
world metres by :class:`~nerfgym.ingest.geo.LocalFrame`. Built as the reference town's roads are
(:mod:`nerfgym.town.roads`):

* a way is cut at every node it shares with another way (or itself) and at its ends: those nodes are the
  intersections, named by their OSM id;
* each piece between intersections a and b is one road: its lanes a->b lie right of the way's centre line,
  b->a left of it (right-hand traffic; a one-way road's lanes are centred on it), lane 0 the innermost. A road
  starts a clearance away from each intersection (the wider road's half width plus the kerb radius) and runs
  along the way's polyline;
* inside an intersection, connector lanes join every arriving lane to the leaving roads (no U-turns): straight
  where the two line up, else a cubic Bezier that is the circular arc where the geometry allows one.

The node names ``a>b:o`` / ``a>b:i`` are those of :mod:`nerfgym.town.roads`, so routes are lists of OSM node
ids, and :func:`nerfgym.town.routes.lanes_through` finds the shortest path between two that no road joins.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from highway_env.road.lane import AbstractLane, LineType, StraightLane
from highway_env.road.road import RoadNetwork

from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.ingest.geo import LocalFrame
from nerfgym.town.config import TownConfig
from nerfgym.town.roads import PolylineLane, intersection_centres, intersection_name

DRIVABLE = ("motorway", "trunk", "primary", "secondary", "tertiary", "unclassified", "residential",
            "living_street", "service", "road")
"""``highway`` values that carry cars; their ``_link`` forms count too. Footways, cycleways, tracks... do not."""
LANE_WIDTH = {"motorway": 3.6, "trunk": 3.5, "primary": 3.5, "secondary": 3.25, "tertiary": 3.0,
              "unclassified": 3.0, "residential": 3.0, "living_street": 2.75, "service": 2.75, "road": 3.0}
"""Lane width [m] per road class where a way has no ``width`` tag (typical European and US values)."""
KERB_RATIO = 2 / 3
"""Kerb radius at intersections over the lane width, by default (the reference town's 0.3 m over 0.45 m)."""


@dataclass
class OsmWay:
    """A drivable way: its OSM id, node ids, tags and node positions (M, 2) [m] in the world frame."""

    id: int
    nodes: list[int]
    tags: dict[str, str]
    xy: np.ndarray


@dataclass
class OsmRoads:
    """What :func:`read_osm` keeps of a file: the frame it projected into and the drivable ways."""

    path: Path
    frame: LocalFrame
    ways: list[OsmWay]
    skipped: dict[str, int] = field(default_factory=dict)  # highway value -> ways left out


def read_osm(path: str | os.PathLike, origin: LocalFrame | None = None) -> OsmRoads:
    """The drivable ways of an OSM file, projected around ``origin`` (default: the centre of their nodes)."""
    import osmium

    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: file not found (expected an OpenStreetMap export, .osm or .osm.pbf)")
    raw: list[tuple[int, list[int], dict[str, str], list[tuple[float, float]]]] = []
    skipped: dict[str, int] = {}
    try:
        for obj in osmium.FileProcessor(str(path)).with_locations():
            if not isinstance(obj, osmium.osm.Way) or "highway" not in obj.tags:
                continue
            kind = obj.tags["highway"]
            if kind.removesuffix("_link") not in DRIVABLE:
                skipped[kind] = skipped.get(kind, 0) + 1
                continue
            refs = [n.ref for n in obj.nodes]
            raw.append((obj.id, refs, dict(obj.tags), [(n.lat, n.lon) for n in obj.nodes]))
    except osmium.InvalidLocationError:
        raise ArtifactError(f"{path}: a way refers to a node the file does not hold (export the area with its "
                            "nodes, e.g. OpenStreetMap's Export button or osmium extract)") from None
    except RuntimeError as e:
        raise ArtifactError(f"{path}: not readable as an OpenStreetMap file ({e})") from None
    if not raw:
        found = ", ".join(f"{k} x{v}" for k, v in sorted(skipped.items())) or "no highway=* ways at all"
        raise ArtifactError(f"{path}: no drivable roads (ways tagged highway=one of {', '.join(DRIVABLE)}); "
                            f"found {found}")
    latlon = np.concatenate([np.array(r[3]) for r in raw])
    if origin is None:
        lo, hi = latlon.min(0), latlon.max(0)
        origin = LocalFrame(float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2))
    ways = [OsmWay(i, refs, tags, origin.to_local(np.array(ll)[:, 0], np.array(ll)[:, 1]))
            for i, refs, tags, ll in raw]
    return OsmRoads(path, origin, ways, skipped)


def _count(tags: dict[str, str], key: str) -> int | None:
    try:
        n = int(tags[key])
    except (KeyError, ValueError):
        return None
    return n if n > 0 else None


def way_lanes(tags: dict[str, str], lane_width: float | None = None) -> tuple[int, int, float]:
    """Lanes forward (along the way's node order), lanes backward, and the lane width [m] of a way's tags.

    Tags that do not parse fall back to the defaults: two lanes (one a one-way road), :data:`LANE_WIDTH`.
    """
    oneway = tags.get("oneway")
    implied = tags.get("highway") == "motorway" or tags.get("junction") == "roundabout"
    one = oneway in ("yes", "true", "1", "-1") or (implied and oneway != "no")
    total = _count(tags, "lanes")
    if one:
        fwd, bwd = total or 1, 0
        if oneway == "-1":
            fwd, bwd = 0, fwd
    else:
        fwd = _count(tags, "lanes:forward") or max(1, (total or 2) // 2)
        bwd = _count(tags, "lanes:backward") or max(1, (total or 2) - fwd)
    width = None
    try:
        width = float(tags.get("width", "").removesuffix("m").strip())
    except ValueError:
        pass
    if width is not None and width > 0:
        w = width / (fwd + bwd)
    else:
        w = lane_width or LANE_WIDTH.get(tags.get("highway", "").removesuffix("_link"), 3.0)
    return fwd, bwd, w


def _cut(xy: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """The polyline xy (M, 2) without its first s0 and last s1 metres."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    a, b = s0, s[-1] - s1
    inner = (s > a) & (s < b)
    ends = [np.array([np.interp(v, s, xy[:, 0]), np.interp(v, s, xy[:, 1])]) for v in (a, b)]
    return np.vstack([ends[0], xy[inner], ends[1]])


def _offset(xy: np.ndarray, d: float) -> np.ndarray:
    """The polyline xy (M, 2) moved d [m] to the right of its direction (mitred corners)."""
    seg = np.diff(xy, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    right = np.stack([seg[:, 1], -seg[:, 0]], -1)
    normal = np.vstack([right[:1], right[:-1] + right[1:], right[-1:]])
    normal /= np.einsum("mk,mk->m", normal, np.vstack([right[:1], right]))[:, None]  # miter: length 1/cos
    return xy + d * normal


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


def osm_road_network(roads: OsmRoads, corner_radius: float | None = None,
                     lane_width: float | None = None) -> RoadNetwork:
    """The road network of :func:`read_osm`'s ways. ``corner_radius`` [m]: the kerb radius at intersections
    (default: :data:`KERB_RATIO` of the lane width); ``lane_width`` [m]: instead of :data:`LANE_WIDTH` where a way
    has no ``width``."""
    for name, value in (("corner_radius", corner_radius), ("lane_width", lane_width)):
        if value is not None and not (value > 0 or name == "corner_radius" and value == 0):
            raise ConfigError(f"osm_road_network: {name} must be > 0 [m], got {value}")
    uses: dict[int, int] = {}
    for way in roads.ways:
        for n in set(way.nodes):
            uses[n] = uses.get(n, 0) + 1
    pieces: dict[tuple[str, str], _Road] = {}
    dropped: list[str] = []
    for way in roads.ways:
        keep = [0] + [k for k in range(1, len(way.nodes)) if way.nodes[k] != way.nodes[k - 1]]
        nodes, xy = [way.nodes[k] for k in keep], way.xy[keep]
        repeats = {n for n in nodes if nodes.count(n) > 1}
        cuts = [0] + [k for k in range(1, len(nodes) - 1) if uses[nodes[k]] > 1 or nodes[k] in repeats] + [
            len(nodes) - 1]
        fwd, bwd, w = way_lanes(way.tags, lane_width)
        for k0, k1 in zip(cuts[:-1], cuts[1:], strict=True):
            a, b = intersection_name_of(nodes[k0]), intersection_name_of(nodes[k1])
            road = _Road(a, b, xy[k0:k1 + 1], fwd, bwd, w)
            key = (min(a, b), max(a, b))
            if a == b:
                dropped.append(f"way {way.id} loops from node {a} back to itself")
            elif key in pieces:
                other = pieces[key]
                mine, theirs = _length(road.xy), _length(other.xy)
                dropped.append(f"way {way.id} joins nodes {a} and {b} a second time; the shorter road is kept")
                if mine < theirs:
                    pieces[key] = road
            else:
                pieces[key] = road
    if dropped:
        warnings.warn(f"{roads.path}: " + "; ".join(dropped[:5]) + (f" (and {len(dropped) - 5} more)"
                                                                   if len(dropped) > 5 else ""), stacklevel=2)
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
        centre = _cut(road.xy, s0, s1)
        for a, b, n, line in ((road.a, road.b, road.fwd, centre), (road.b, road.a, road.bwd, centre[::-1])):
            lanes = []
            for k in range(n):
                off = (k + 0.5) * road.width if road.fwd and road.bwd else (k + 0.5 - n / 2) * road.width
                pts = _offset(line, off)
                types = [LineType.CONTINUOUS_LINE if k == 0 else LineType.STRIPED,
                         LineType.STRIPED if k < n - 1 else LineType.CONTINUOUS_LINE]
                net.add_lane(f"{a}>{b}:o", f"{a}>{b}:i", _lane(pts, road.width, types))
                d0, d1 = _unit(pts[1] - pts[0]), _unit(pts[-1] - pts[-2])
                lanes.append((pts[0], d0, pts[-1], d1))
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
            for k, (_, _, p, d) in enumerate(arriving):
                q, e, _, _ = leaving[min(k, len(leaving) - 1)]
                net.add_lane(f"{a}>{b}:i", f"{b}>{c}:o", _connector(p, d, q, e, width))
    return net


def intersection_name_of(node_id: int) -> str:
    """An OSM node's intersection name in the road network: its id."""
    return str(node_id)


def _length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def write_osm(path: str | os.PathLike, frame: LocalFrame, nodes: dict[int, np.ndarray],
              ways: list[tuple[int, list[int], dict[str, str]]]) -> None:
    """Write nodes (id -> world xy [m]) and ways (id, node ids, tags) as an OSM file, atomically."""
    import osmium

    path = Path(path)
    ids = list(nodes)
    lat, lon = frame.to_geodetic(np.array([nodes[i] for i in ids]))
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}{''.join(path.suffixes)}")
    try:
        with osmium.SimpleWriter(str(tmp), overwrite=True) as writer:
            for i, la, lo in zip(ids, lat, lon, strict=True):
                writer.add_node(osmium.osm.mutable.Node(id=i, location=(float(lo), float(la)), tags={}))
            for i, refs, tags in ways:
                writer.add_way(osmium.osm.mutable.Way(id=i, nodes=refs, tags=tags))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def town_osm(path: str | os.PathLike, config: TownConfig, frame: LocalFrame) -> dict[str, int]:
    """The reference town's roads as an OSM file, as a mapper would draw them: each row and each column of the
    grid is one residential way through its intersections, two lanes wide (``width`` tagged), and a footway
    crosses the town. Returns each intersection's OSM node id by its name (``"i,j"``)."""
    centres = intersection_centres(config)
    ids = {name: 1000 + k for k, name in enumerate(centres)}
    nodes = {ids[n]: xy for n, xy in centres.items()}
    tags = {"highway": "residential", "lanes": "2", "width": f"{2 * config.lane_width:g}"}
    g = config.grid
    ways = [(100 + j, [ids[intersection_name(i, j)] for i in range(g)], dict(tags)) for j in range(g)]
    ways += [(200 + i, [ids[intersection_name(i, j)] for j in range(g)], dict(tags)) for i in range(g)]
    nodes[1] = np.array([-0.5, -0.5])
    nodes[2] = np.array([(g - 1) * config.block + 0.5, (g - 1) * config.block + 0.5])
    ways.append((300, [1, 2], {"highway": "footway"}))
    write_osm(path, frame, nodes, ways)
    return ids
