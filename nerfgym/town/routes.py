"""Routes: sequences of lanes through the road graph, sampled once into a dense centre line.

A route is given by the intersections it visits, e.g. ``["0,0", "1,0", "1,1"]``: the road lane
from each intersection to the next, joined by the connector lanes inside the intersections. The
car's route position is then a nearest-point search in a short window of that centre line, which
keeps highway-env's search over every lane (``Vehicle.step``) off the env's hot path. The points' spacing and
the window follow the road's scale (:func:`nerfgym.scale.road_scale`), and the window reaches as far ahead as
the car can drive between two searches.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from highway_env.road.road import RoadNetwork

from nerfgym.errors import ConfigError
from nerfgym.scale import road_scale
from nerfgym.town.roads import LaneIndex

# at scale 1, times the road's scale
SPACING = 0.01  # [m] between centre-line points
WINDOW = (0.2, 0.6)  # [m] searched behind and ahead of the last known position, beyond the car's own reach

# Three routes every grid town (3 x 3 intersections or more) has, as in the paper's three trajectories.
NAMED_ROUTES: dict[str, list[str]] = {
    "loop": ["0,0", "1,0", "1,1", "0,1", "0,0", "1,0"],  # round one block: left turns
    "outer": ["0,0", "0,1", "0,2", "1,2", "2,2", "2,1", "2,0", "1,0", "0,0"],  # the perimeter: right turns, straights
    "zigzag": ["0,0", "1,0", "1,1", "2,1", "2,2", "1,2", "1,1", "0,1"],  # left and right turns mixed
}


def default_route(net: RoadNetwork, start: str | None = None) -> str | list[str]:
    """The route an env drives when none is given: "loop" where the roads have it (a reference town), else a
    long one through the map, from the busiest intersection nearest its middle (or from ``start``, a map's
    intersection), straight on at each intersection where it can be, never through one twice, until no road
    leads on."""
    roads = _roads(net)
    if start is None and "0,0" in roads and "1,0" in {b for b, *_ in roads["0,0"]}:
        return "loop"
    if not roads:
        raise ConfigError("route: the road network has no roads")
    if start is None:
        xy = {a: np.asarray(net.graph[f"{a}>{r[0][0]}:o"][f"{a}>{r[0][0]}:i"][0].position(0.0, 0.0))
              for a, r in roads.items()}
        middle = np.mean(list(xy.values()), axis=0)
        start = max(roads, key=lambda a: (len(roads[a]), -float(np.linalg.norm(xy[a] - middle))))
    return _walk(net, roads, start)


Road = tuple[str, np.ndarray, np.ndarray, float]
"""A road leaving an intersection: where it leads, its heading (a unit vector) as it leaves and as it arrives,
its length [m]."""


def _roads(net: RoadNetwork) -> dict[str, list[Road]]:
    """Each intersection's leaving roads."""
    roads: dict[str, list[Road]] = {}
    for u, out in net.graph.items():
        for v, lanes in out.items():
            if u.endswith(":o") and v.endswith(":i") and u[:-2] == v[:-2]:
                a, b = u[:-2].split(">")
                lane = lanes[0]
                heading = [np.array([np.cos(h), np.sin(h)]) for h in (lane.heading_at(0.0),
                                                                       lane.heading_at(lane.length))]
                roads.setdefault(a, []).append((b, heading[0], heading[1], lane.length))
    return roads


def _walk(net: RoadNetwork, roads: dict[str, list[Road]], start: str) -> list[str]:
    """From ``start`` along its longest road, then straight on where it can (where a connector turns that way),
    never through one twice."""
    if start not in roads:
        raise ConfigError(f"route: no road leaves intersection {start!r} in this road network")
    b, _, arriving, _ = max(roads[start], key=lambda r: r[3])
    nodes, seen = [start, b], {start, b}
    while True:
        turns = net.graph.get(f"{nodes[-2]}>{nodes[-1]}:i", {})
        ahead = [r for r in roads.get(nodes[-1], []) if r[0] not in seen and f"{nodes[-1]}>{r[0]}:o" in turns]
        if not ahead:
            return nodes
        b, _, arriving, _ = max(ahead, key=lambda r: float(r[1] @ arriving))  # the straightest on
        nodes.append(b)
        seen.add(b)


def tours(net: RoadNetwork, length: float, shortest: float = 0.0, seed: int = 0) -> list[Route]:
    """Routes through a map that add up to ``length`` [m] (or all there are): :func:`default_route` from
    intersections drawn at random with ``seed``, each kept if it is ``shortest`` [m] long or more and starts
    where no kept one passed."""
    roads = _roads(net)  # once, not per start
    starts = sorted(roads)
    order = np.random.default_rng(seed).permutation(len(starts))
    kept: list[Route] = []
    passed: set[str] = set()
    for k in order:
        if sum(r.length for r in kept) >= length:
            break
        if starts[k] in passed:
            continue
        nodes = _walk(net, roads, starts[k])
        route = Route.build(net, list(nodes)) if len(nodes) > 1 else None
        if route is not None and route.length >= shortest:
            kept.append(route)
            passed.update(nodes)
    return kept


def lanes_through(net: RoadNetwork, nodes: list[str]) -> list[LaneIndex]:
    """The lanes that drive through intersections ``nodes`` in order. Between two that no road joins, the
    shortest way by length (a map's routes need name only where they start, turn off and end)."""
    if len(nodes) < 2:
        raise ConfigError(f"route: needs at least two intersections, got {nodes}")
    lanes: list[LaneIndex] = []
    for k, (a, b) in enumerate(zip(nodes[:-1], nodes[1:], strict=True)):
        road = (f"{a}>{b}:o", f"{a}>{b}:i", 0)
        if road[1] not in net.graph.get(road[0], {}):
            lanes += _shortest(net, lanes[-1][1] if lanes else None, a, b)
            continue
        if lanes:
            lanes.append((lanes[-1][1], road[0], 0))
            if road[0] not in net.graph.get(lanes[-1][0], {}):
                raise ConfigError(f"route: cannot turn from {nodes[k - 1]!r} through {a!r} to {b!r} (no connector "
                                  "turns that way: no U-turns, nor turns back as sharp)")
        lanes.append(road)
    return lanes


def _shortest(net: RoadNetwork, arrived: str | None, a: str, b: str) -> list[LaneIndex]:
    """The shortest lanes from intersection a (arrived by lane node ``arrived``, or leaving it any way) to b."""
    import networkx as nx

    graph = nx.DiGraph()
    for u, out in net.graph.items():
        for v, lanes in out.items():
            graph.add_edge(u, v, length=lanes[0].length)
    start, goal = ("start",), ("goal",)  # tuples: no lane node is named so
    sources = [arrived] if arrived else [u for u in net.graph if u.startswith(f"{a}>") and u.endswith(":o")]
    targets = [u for u in graph.nodes if isinstance(u, str) and u.endswith(f">{b}:i")]
    for name, found in ((a, sources), (b, targets)):
        if not found:
            raise ConfigError(f"route: no road {'leaves' if name == a else 'reaches'} intersection {name!r} in "
                              "this road network")
    graph.add_edges_from([(start, u, {"length": 0.0}) for u in sources])
    graph.add_edges_from([(u, goal, {"length": 0.0}) for u in targets])
    try:
        path = nx.shortest_path(graph, start, goal, weight="length")[1:-1]
    except nx.NetworkXNoPath:
        raise ConfigError(f"route: no way from intersection {a!r} to {b!r} in this road network") from None
    return [(u, v, 0) for u, v in zip(path[:-1], path[1:], strict=True)]


@dataclass
class Route:
    """A route's centre line: points xy (M, 2) [m], arc length s (M,) [m], heading (M,) [rad], ``spacing`` [m]
    apart in a road of ``scale``."""

    name: str
    lanes: list[LaneIndex]
    xy: np.ndarray
    s: np.ndarray
    heading: np.ndarray
    scale: float = 1.0

    @classmethod
    def build(cls, net: RoadNetwork, route: str | list[str]) -> Route:
        """From a name in :data:`NAMED_ROUTES` or a list of intersection names."""
        if isinstance(route, str):
            if route not in NAMED_ROUTES:
                raise ConfigError(f"route: unknown route {route!r}; named routes are {sorted(NAMED_ROUTES)}, "
                                  "or pass a list of intersections such as ['0,0', '1,0', '1,1']")
            name, nodes = route, NAMED_ROUTES[route]
        else:
            name, nodes = "->".join(route), list(route)
        lanes = lanes_through(net, nodes)
        scale = road_scale(net)
        xy, heading, s, start = [], [], [], 0.0
        for k, idx in enumerate(lanes):
            lane = net.get_lane(idx)
            n = max(2, int(np.ceil(lane.length / (SPACING * scale))))
            ls = np.linspace(0.0, lane.length, n + 1)[: None if k == len(lanes) - 1 else -1]
            xy += [lane.position(v, 0.0) for v in ls]
            heading += [lane.heading_at(v) for v in ls]
            s.append(start + ls)
            start += lane.length
        return cls(name, lanes, np.array(xy), np.concatenate(s), np.unwrap(np.array(heading)), scale)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centre-line points (N, 2) and headings (N,) at arc lengths s (N,), clamped to the route."""
        s = np.clip(s, 0.0, self.length)
        x, y = np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])
        return np.stack([x, y], -1), np.interp(s, self.s, self.heading)

    def offset(self, s: np.ndarray, lateral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (N, 2) ``lateral`` (N,) [m, left positive] off the centre line at arc lengths s (N,), and the
        centre line's headings (N,) there: the inverse of :meth:`project`."""
        xy, h = self.at(s)
        return np.stack([xy[:, 0] - np.sin(h) * lateral, xy[:, 1] + np.cos(h) * lateral], -1), h

    @cached_property
    def _tree(self):
        from scipy.spatial import cKDTree

        return cKDTree(self.xy)

    def window(self, reach: float) -> np.ndarray:
        """(K,) point offsets searched around the last known point by a car that drives at most ``reach`` [m]
        between two searches: :data:`WINDOW` behind and ahead, and twice ``reach`` further ahead."""
        spacing = SPACING * self.scale
        behind, ahead = (round(v * self.scale / spacing) for v in WINDOW)
        return np.arange(-behind, ahead + int(np.ceil(2 * reach / spacing)))

    def project(self, xy: np.ndarray, hint: np.ndarray | None = None,
                reach: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Nearest centre-line point index (N,) and signed lateral offset (N,) [m, left positive] of xy (N, 2).

        With ``hint`` (N,) the last indices, only a window around them is searched (:meth:`window`): ``reach`` [m],
        the farthest a car drives since those indices.
        """
        if hint is None:  # the nearest of all points: a k-d tree, not (N, M) distances (GBs on a city's route)
            dist, near = self._tree.query(xy, k=min(2, len(self.xy)))
            near = near.reshape(len(xy), -1)
            tie = (dist.reshape(len(xy), -1)[:, -1] == dist.reshape(len(xy), -1)[:, 0]) & (near[:, -1] < near[:, 0])
            idx = np.where(tie, near[:, -1], near[:, 0])  # of two as near, the first along the route, as argmin
        else:
            cand = np.clip(hint[:, None] + self.window(reach)[None], 0, len(self.s) - 1)
            d = ((xy[:, None, :] - self.xy[cand]) ** 2).sum(-1)
            idx = cand[np.arange(len(xy)), d.argmin(1)]
        h = self.heading[idx]
        delta = xy - self.xy[idx]
        return idx, np.cos(h) * delta[:, 1] - np.sin(h) * delta[:, 0]


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
