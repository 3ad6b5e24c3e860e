"""The town's road graph, built from highway-env lanes, and its JSON file.

A road between intersections a and b is two :class:`StraightLane` s, one per direction (right-hand
traffic). Node names: the lane a->b runs from ``"a>b:o"`` (leaving a) to ``"a>b:i"`` (arriving
at b). Inside intersection b, connector lanes join every ``"a>b:i"`` to every ``"b>c:o"`` with
c != a: straight through, or a quarter circle for turns. The drivable surface is the union of
all lanes, so the kerbs' rounded corners come from the turning lanes.

highway-env's lateral coordinate is positive to the *left* of the direction of travel in our
world frame (x east, y north); its ``CircularLane(clockwise=True)`` turns left (counter-clockwise
seen from above) because highway-env's own screen frame has y pointing down.
"""

from __future__ import annotations

import copy
import os
from itertools import product

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, LineType, StraightLane
from highway_env.road.road import RoadNetwork
from highway_env.utils import get_class_path

from nerfgym.errors import ArtifactError
from nerfgym.io import read_artifact, write_artifact
from nerfgym.town.config import TownConfig

ROAD_FORMAT = "nerfgym.road_network"
ROAD_FORMAT_VERSION = 1

LaneIndex = tuple[str, str, int]


class PolylineLane(AbstractLane):
    """A lane whose centre line is a polyline (M, 2) [m]: a road from a map, or a curved connector.

    highway-env's own ``PolyLane`` resamples its points every metre (a 1/10-scale town's turns vanish) and does
    not survive ``to_config``/``from_config``; this one keeps its points as given. Lateral is positive to the
    left of the direction of travel, as in ``StraightLane``.
    """

    def __init__(self, points, width: float, line_types=None, forbidden: bool = False, speed_limit: float = 20,
                 priority: int = 0) -> None:
        self.points = np.asarray(points, dtype=np.float64)
        if self.points.ndim != 2 or self.points.shape[1] != 2 or len(self.points) < 2:
            raise ValueError(f"PolylineLane: points must be (M >= 2, 2), got shape {self.points.shape}")
        seg = np.diff(self.points, axis=0)
        self.seg_length = np.linalg.norm(seg, axis=1)
        if not (self.seg_length > 0).all():
            raise ValueError("PolylineLane: consecutive points must differ")
        self.seg_dir = seg / self.seg_length[:, None]
        self.seg_start = np.concatenate([[0.0], np.cumsum(self.seg_length)[:-1]])
        self.length = float(self.seg_length.sum())
        self.width = width
        self.line_types = line_types or [LineType.NONE, LineType.NONE]
        self.forbidden, self.speed_limit, self.priority = forbidden, speed_limit, priority

    def _segment(self, longitudinal: float) -> int:
        k = int(np.searchsorted(self.seg_start, longitudinal, side="right")) - 1
        return min(max(k, 0), len(self.seg_length) - 1)

    def centre(self, longitudinal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``position(s, 0)`` (N, 2) [m] and ``heading_at(s)`` (N,) [rad] at every ``s`` of ``longitudinal`` (N,)
        at once."""
        s = np.asarray(longitudinal, dtype=np.float64)
        k = np.clip(np.searchsorted(self.seg_start, s, side="right") - 1, 0, len(self.seg_length) - 1)
        d = self.seg_dir[k]
        return self.points[k] + d * (s - self.seg_start[k])[:, None], np.arctan2(d[:, 1], d[:, 0])

    def position(self, longitudinal: float, lateral: float) -> np.ndarray:
        k = self._segment(longitudinal)
        d = self.seg_dir[k]
        return self.points[k] + d * (longitudinal - self.seg_start[k]) + np.array([-d[1], d[0]]) * lateral

    def heading_at(self, longitudinal: float) -> float:
        d = self.seg_dir[self._segment(longitudinal)]
        return float(np.arctan2(d[1], d[0]))

    def width_at(self, longitudinal: float) -> float:
        return self.width

    def local_coordinates(self, position: np.ndarray) -> tuple[float, float]:
        s, lat = local_coordinates(self, np.asarray(position, dtype=np.float64)[None])
        return float(s[0]), float(lat[0])

    def to_config(self) -> dict:
        return {"class_path": get_class_path(self.__class__),
                "config": {"points": self.points.tolist(), "width": self.width, "line_types": self.line_types,
                           "forbidden": self.forbidden, "speed_limit": self.speed_limit,
                           "priority": self.priority}}


def intersection_name(i: int, j: int) -> str:
    return f"{i},{j}"


def intersection_centres(config: TownConfig) -> dict[str, np.ndarray]:
    """Intersection name -> centre (x, y) [m]. The grid's south-west intersection is at (0, 0)."""
    return {
        intersection_name(i, j): np.array([i * config.block, j * config.block])
        for i, j in product(range(config.grid), range(config.grid))
    }


def _neighbours(config: TownConfig, name: str) -> list[str]:
    i, j = (int(v) for v in name.split(","))
    cand = [(i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)]
    return [intersection_name(a, b) for a, b in cand if 0 <= a < config.grid and 0 <= b < config.grid]


def _right_normal(d: np.ndarray) -> np.ndarray:
    return np.array([d[1], -d[0]])


def build_road_network(config: TownConfig) -> RoadNetwork:
    """The grid's road graph: two-lane roads between intersections and connector lanes inside them."""
    centres = intersection_centres(config)
    w, s = config.lane_width, config.clearance
    net = RoadNetwork()
    edge = [LineType.CONTINUOUS_LINE, LineType.STRIPED]
    for a, ca in centres.items():
        for b in _neighbours(config, a):
            d = (centres[b] - ca) / np.linalg.norm(centres[b] - ca)
            off = _right_normal(d) * w / 2
            net.add_lane(f"{a}>{b}:o", f"{a}>{b}:i", StraightLane(ca + d * s + off, centres[b] - d * s + off, w, edge))
    for b, cb in centres.items():
        for a in _neighbours(config, b):
            d = (cb - centres[a]) / np.linalg.norm(cb - centres[a])
            r = _right_normal(d)
            p_in = cb - d * s + r * w / 2
            for c in _neighbours(config, b):
                if c == a:
                    continue  # no U-turns
                e = (centres[c] - cb) / np.linalg.norm(centres[c] - cb)
                p_out = cb + e * s + _right_normal(e) * w / 2
                turn = d[0] * e[1] - d[1] * e[0]  # > 0: left turn, < 0: right turn
                if abs(turn) < 1e-9:
                    lane: AbstractLane = StraightLane(p_in, p_out, w, [LineType.NONE, LineType.NONE])
                else:
                    left = bool(turn > 0)
                    radius = s + w / 2 if left else s - w / 2
                    centre = p_in + (-r if left else r) * radius
                    start = np.arctan2(*(p_in - centre)[::-1])
                    end = start + (np.pi / 2 if left else -np.pi / 2)
                    lane = CircularLane(centre, radius, start, end, clockwise=left, width=w,
                                        line_types=[LineType.NONE, LineType.NONE])
                net.add_lane(f"{a}>{b}:i", f"{b}>{c}:o", lane)
    return net


def lane_indices(net: RoadNetwork) -> list[LaneIndex]:
    """Every lane of the network, in a stable order."""
    return [(u, v, k) for u in sorted(net.graph) for v in sorted(net.graph[u]) for k in range(len(net.graph[u][v]))]


def sample_lane_points(net: RoadNetwork, n: int, rng: np.random.Generator,
                       lateral_share: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 2) [m] spread uniformly over the network's lanes (a lane drawn with probability in
    proportion to its length, a position uniform along it), and the lane headings (n,) [rad] there.

    With ``lateral_share`` > 0 the points are offset uniformly across that share of the lane width;
    with 0 they lie on the lane centres (and no lateral offsets are drawn from ``rng``).
    """
    lanes = [net.get_lane(i) for i in lane_indices(net)]
    lengths = np.array([lane.length for lane in lanes])
    pick = rng.choice(len(lanes), n, p=lengths / lengths.sum())
    u = rng.random(n)
    v = rng.uniform(-0.5, 0.5, n) if lateral_share > 0 else np.zeros(n)
    xy, heading = np.empty((n, 2)), np.empty(n)
    for k in range(n):
        lane = lanes[pick[k]]
        s = u[k] * lane.length
        xy[k] = lane.position(s, v[k] * lateral_share * lane.width_at(s))
        heading[k] = lane.heading_at(s)
    return xy, heading


def is_road_segment(index: LaneIndex) -> bool:
    """True for a lane between intersections, False for a connector inside one."""
    return index[0].endswith(":o")


def local_coordinates(lane: AbstractLane, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised ``lane.local_coordinates``: xy (M, 2) [m] -> longitudinal (M,), lateral (M,) [m].

    highway-env only converts one point at a time; rasterising the ground needs millions.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if isinstance(lane, StraightLane):
        delta = xy - lane.start
        return delta @ lane.direction, delta @ lane.direction_lateral
    if isinstance(lane, CircularLane):
        delta = xy - lane.center
        phi = np.arctan2(delta[:, 1], delta[:, 0])
        phi = lane.start_phase + (phi - lane.start_phase + np.pi) % (2 * np.pi) - np.pi
        r = np.linalg.norm(delta, axis=1)
        return lane.direction * (phi - lane.start_phase) * lane.radius, lane.direction * (lane.radius - r)
    if isinstance(lane, PolylineLane):  # the nearest point over all segments, clamped to each
        delta = xy[:, None, :] - lane.points[None, :-1]
        t = np.clip(np.einsum("msk,sk->ms", delta, lane.seg_dir), 0.0, lane.seg_length)
        foot = lane.points[None, :-1] + t[..., None] * lane.seg_dir
        k = ((xy[:, None, :] - foot) ** 2).sum(-1).argmin(1)
        m = np.arange(len(xy))
        d, rel = lane.seg_dir[k], delta[m, k]
        along = np.einsum("mk,mk->m", rel, d)
        s = lane.seg_start[k] + np.where((k == 0) | (k == len(lane.seg_length) - 1), along, t[m, k])
        return s, d[:, 0] * rel[:, 1] - d[:, 1] * rel[:, 0]
    raise TypeError(f"local_coordinates: unsupported lane type {type(lane).__name__}")


def on_road(net: RoadNetwork, xy: np.ndarray) -> np.ndarray:
    """(M,) bool: which points (M, 2) lie on some lane's surface."""
    xy = np.asarray(xy, dtype=np.float64)
    inside = np.zeros(len(xy), dtype=bool)
    for idx in lane_indices(net):
        lane = net.get_lane(idx)
        s, lat = local_coordinates(lane, xy)
        inside |= (np.abs(lat) <= lane.width / 2) & (s >= 0) & (s <= lane.length)
    return inside


def drivable_raster(net: RoadNetwork, bounds: tuple[float, float, float, float], resolution: float) -> np.ndarray:
    """(H, W) bool raster of :func:`on_road` over ``bounds`` (xmin, ymin, xmax, ymax) [m].

    Cell (r, c) has its centre at (xmin + (c + 0.5) res, ymin + (r + 0.5) res). Each lane fills only
    the cells of its bounding box, so this takes milliseconds where :func:`on_road` on every cell
    would take seconds.
    """
    xmin, ymin, xmax, ymax = bounds
    w, h = int(np.ceil((xmax - xmin) / resolution)), int(np.ceil((ymax - ymin) / resolution))
    out = np.zeros((h, w), dtype=bool)
    for idx in lane_indices(net):
        lane = net.get_lane(idx)
        s = np.linspace(0, lane.length, 16)
        if isinstance(lane, PolylineLane):
            s = np.union1d(s, lane.seg_start)  # its corners too, which 16 samples may miss
        pts = np.array([lane.position(v, lat) for v in s for lat in (-lane.width / 2, lane.width / 2)])
        c0, r0 = np.floor((pts.min(0) - (xmin, ymin)) / resolution).astype(int) - 1
        c1, r1 = np.ceil((pts.max(0) - (xmin, ymin)) / resolution).astype(int) + 1
        c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, w), min(r1, h)
        if c1 <= c0 or r1 <= r0:
            continue
        cc, rr = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
        xy = np.stack([xmin + (cc.ravel() + 0.5) * resolution, ymin + (rr.ravel() + 0.5) * resolution], 1)
        ls, lat = local_coordinates(lane, xy)
        inside = (np.abs(lat) <= lane.width / 2) & (ls >= 0) & (ls <= lane.length)
        out[rr.ravel()[inside], cc.ravel()[inside]] = True
    return out


def save_road_network(path: str | os.PathLike, net: RoadNetwork, config: dict) -> None:
    """Write the road graph as versioned JSON; ``graph`` is highway-env's ``RoadNetwork.to_config()``."""
    write_artifact(path, ROAD_FORMAT, ROAD_FORMAT_VERSION, config, {"graph": net.to_config()})


def load_road_network(path: str | os.PathLike) -> RoadNetwork:
    """Read a road graph written by :func:`save_road_network` (or by hand in the same form)."""
    data = read_artifact(path, ROAD_FORMAT, ROAD_FORMAT_VERSION)
    graph = data.get("graph")
    if not isinstance(graph, dict) or not graph:
        raise ArtifactError(f"{path}: field 'graph' must be a non-empty object of lanes")
    try:
        net = RoadNetwork.from_config(copy.deepcopy(graph))  # from_config mutates its input
    except Exception as e:  # highway-env raises KeyError/TypeError/ImportError on bad lane entries
        raise ArtifactError(f"{path}: field 'graph' holds an invalid lane ({type(e).__name__}: {e})") from None
    return net
