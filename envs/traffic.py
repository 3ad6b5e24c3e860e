"""Traffic: other cars on the road graph, driven by the Intelligent Driver Model along lanes through the
intersections, with a right-of-way rule there.

Reads the scene's road network once (:func:`lane_map`: every lane sampled every centimetre, its successors, which
connectors inside an intersection cross, and the slots cars are spawned in); holds N cars in each of E envs. Each
step moves them along their lanes (a random successor at each lane's end), then computes every car's IDM
acceleration, the ego car's included (its cruise control and the expert's speed), after the right-of-way rule:
a car may enter an intersection only when no car holds a connector crossing its own and its exit has room; the
nearest to its stop line goes first, the others stop at the line. A car that reaches a dead end, or waits longer
than ``STUCK_TIME``, leaves and is respawned at a free slot away from the ego car. Private to ``envs/``: the fleet
runs it.

highway-env's ``IDMVehicle`` is the model and the oracle (its constants, scaled to the car's size; the tests compare
the accelerations), not the code that runs: 8 of its vehicles cost 10.5 ms a step on 2 cores, six times a
traffic-free env step (``benchmarks/bench_traffic.py``), so two numba kernels step every car of every env at once.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from numba import njit

from nerfgym.envs.car import footprint
from nerfgym.errors import ConfigError
from nerfgym.town.roads import is_road_segment, lane_indices

SPACING = 0.01  # [m] between a lane's sample points
MARGIN = 0.05  # [m] a waiting car's front bumper stops this far before its stop line
SPAWN_DISTANCE = 2.0  # [m] cars are spawned at least this far from the ego car
STUCK_TIME = 30.0  # [s] a car waiting longer (a gridlock) leaves and is respawned
SPEED_SPREAD = 0.2  # each car's desired speed is traffic_speed times a uniform draw in 1 +- this
PALETTE = np.array([[200, 40, 40], [40, 90, 200], [230, 200, 60], [235, 235, 235], [40, 40, 45], [60, 150, 80],
                    [150, 150, 160], [230, 120, 30]], np.uint8)


@dataclass(frozen=True)
class IDM:
    """highway-env's ``IDMVehicle`` constants, scaled from its 5 m car to ``length``: distances and accelerations
    by ``length / 5``, times unchanged."""

    a: float  # comfortable acceleration [m/s^2]
    b: float  # comfortable deceleration [m/s^2], positive
    acc_max: float  # [m/s^2]: accelerations are clipped to +- this
    d0: float  # jam distance, centre to centre [m] (highway-env's DISTANCE_WANTED, the car's length included)
    time_gap: float  # [s]
    delta: float  # exponent of the speed term

    @classmethod
    def scaled(cls, length: float) -> IDM:
        k = length / IDMVehicle.LENGTH
        return cls(IDMVehicle.COMFORT_ACC_MAX * k, -IDMVehicle.COMFORT_ACC_MIN * k, IDMVehicle.ACC_MAX * k,
                   IDMVehicle.DISTANCE_WANTED * k, IDMVehicle.TIME_WANTED, IDMVehicle.DELTA)


@njit(cache=True)
def idm_acceleration(v: float, v0: float, d: float, dv: float, a: float, b: float, acc_max: float, d0: float,
                     time_gap: float, delta: float) -> float:
    """highway-env's ``IDMVehicle.acceleration`` (unprojected speeds): speed v towards v0 [m/s], a leader d [m]
    ahead, centre to centre (inf: none), dv = v - its speed."""
    acc = a * (1.0 - (max(v, 0.0) / max(abs(v0), 1e-2)) ** delta)
    if d < math.inf:
        d_star = d0 + v * time_gap + v * dv / (2.0 * math.sqrt(a * b))
        acc -= a * (d_star / max(d, 1e-2)) ** 2
    return min(max(acc, -acc_max), acc_max)


@dataclass(frozen=True)
class LaneMap:
    """A road network as arrays: lane ``i`` is points ``xy[start[i]:start[i] + count[i]]`` (every ``SPACING`` m)
    with ``heading``; ``length`` (L,) [m]; ``succ`` (L, K) the lanes that follow (-1 pads); ``connector`` (L,)
    whether it lies inside an intersection; ``conflict`` (L, L) connectors that cars cannot drive at once;
    ``slot_lane``, ``slot_s``, ``slot_xy`` and ``slot_heading`` where cars are spawned (one per ``slot`` m of the road
    lanes, away from their ends)."""

    ids: dict
    xy: np.ndarray
    heading: np.ndarray
    start: np.ndarray
    count: np.ndarray
    length: np.ndarray
    succ: np.ndarray
    connector: np.ndarray
    conflict: np.ndarray
    slot_lane: np.ndarray
    slot_s: np.ndarray
    slot_xy: np.ndarray
    slot_heading: np.ndarray
    slot: float

    def pose(self, lane: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y [m], heading [rad] of points ``s`` [m] along lanes ``lane`` (same shapes)."""
        k = self.start[lane] + np.minimum(np.maximum((s / SPACING).astype(np.int64), 0), self.count[lane] - 1)
        return self.xy[k, 0], self.xy[k, 1], self.heading[k]


@functools.lru_cache(maxsize=8)
def lane_map(net, length: float, width: float) -> LaneMap:
    """The :class:`LaneMap` of road network ``net`` for cars of ``length`` x ``width`` [m] (built once)."""
    index = lane_indices(net)
    ids = {idx: i for i, idx in enumerate(index)}
    lanes = [net.get_lane(idx) for idx in index]
    lengths = np.array([lane.length for lane in lanes])
    xy, heading, count = [], [], []
    for lane in lanes:
        s = np.arange(0.0, lane.length + SPACING / 2, SPACING)
        xy.append(np.array([lane.position(v, 0.0) for v in s]))
        heading.append(np.array([lane.heading_at(v) for v in s]))
        count.append(len(s))
    succ_lists = [[ids[(idx[1], v, k)] for v in sorted(net.graph.get(idx[1], {}))
                   for k in range(len(net.graph[idx[1]][v]))] for idx in index]
    succ = np.full((len(index), max(1, max(map(len, succ_lists)))), -1, np.int64)
    for i, nxt in enumerate(succ_lists):
        succ[i, :len(nxt)] = nxt
    connector = np.array([not is_road_segment(idx) for idx in index])
    conflict = _conflicts(index, lanes, connector, length, width)
    slot = 1.25 * IDM.scaled(length).d0
    slot_lane, slot_s = [], []
    for i, lane in enumerate(lanes):
        room = lane.length - 2 * length
        if connector[i] or room < 0:
            continue
        n = int(room // slot) + 1
        slot_lane += [i] * n
        slot_s += list(lane.length / 2 + (np.arange(n) - (n - 1) / 2) * slot)
    slot_xy = np.array([lanes[i].position(s, 0.0) for i, s in zip(slot_lane, slot_s, strict=True)]).reshape(-1, 2)
    slot_heading = np.array([lanes[i].heading_at(s) for i, s in zip(slot_lane, slot_s, strict=True)])
    return LaneMap(ids, np.concatenate(xy), np.concatenate(heading), np.cumsum([0] + count[:-1]), np.array(count),
                   lengths, succ, connector, conflict, np.array(slot_lane, np.int64), np.array(slot_s), slot_xy,
                   slot_heading, slot)


def _conflicts(index, lanes, connector, length: float, width: float) -> np.ndarray:
    """(L, L) bool: two connectors of one intersection along which two cars' bodies (with 2 cm to spare) can touch;
    every connector conflicts with itself."""
    conflict = np.zeros((len(index), len(index)), bool)
    junction: dict[str, list[int]] = {}
    for i, idx in enumerate(index):
        if connector[i]:
            junction.setdefault(idx[0].split(">")[1].split(":")[0], []).append(i)
    step = length / 4
    for members in junction.values():
        poses = []
        for i in members:
            s = np.linspace(0.0, lanes[i].length, max(2, int(np.ceil(lanes[i].length / step)) + 1))
            poses.append(np.array([[*lanes[i].position(v, 0.0), lanes[i].heading_at(v)] for v in s]))
        for a, i in enumerate(members):
            for b, j in enumerate(members):
                p, q = np.repeat(poses[a], len(poses[b]), 0), np.tile(poses[b], (len(poses[a]), 1))
                conflict[i, j] = rectangles_overlap(p, q, length + 0.02, width + 0.02).any()
    return conflict


def rectangles_overlap(a: np.ndarray, b: np.ndarray, length: float, width: float) -> np.ndarray:
    """(...,) bool: whether cars at poses a and b (..., 3) [x, y, yaw], rectangles of ``length`` x ``width`` [m],
    overlap (separating axis test)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    ca = footprint(a[..., 0].ravel(), a[..., 1].ravel(), a[..., 2].ravel(), length, width)
    cb = footprint(b[..., 0].ravel(), b[..., 1].ravel(), b[..., 2].ravel(), length, width)
    separated = np.zeros(len(ca), bool)
    for yaw in (a[..., 2].ravel(), b[..., 2].ravel()):
        for axis in (np.stack([np.cos(yaw), np.sin(yaw)], -1), np.stack([-np.sin(yaw), np.cos(yaw)], -1)):
            pa, pb = np.einsum("nkd,nd->nk", ca, axis), np.einsum("nkd,nd->nk", cb, axis)
            separated |= (pa.max(1) < pb.min(1)) | (pb.max(1) < pa.min(1))
    return ~separated.reshape(a.shape[:-1])


@njit(cache=True)
def _update(lane, s, v, v0, path, grant, present, length, connector, conflict, car_length, approach, a, b,
            acc_max, d0, time_gap, delta, acc, gap, lead_v):
    """Right of way, leaders and IDM accelerations of every car of every env (E, M), in place: ``grant`` (E, M) the
    connector each car may enter (-1: none), ``acc`` [m/s^2], ``gap`` to the car ahead, bumper to bumper [m] (inf:
    none within two lanes), ``lead_v`` its speed (nan: none). ``path`` (E, M, 2) the next two lanes (-1: none)."""
    n_env, m = lane.shape
    for e in range(n_env):
        head = np.ones(m, np.bool_)  # no car ahead on the same lane: the queue's head
        for i in range(m):
            for j in range(m):
                if j != i and present[e, j] and lane[e, j] == lane[e, i] and s[e, j] > s[e, i]:
                    head[i] = False
        for i in range(m):  # a car on a connector holds it; a grant lapses for a connector no longer next, or behind
            if present[e, i] and connector[lane[e, i]]:
                grant[e, i] = lane[e, i]
            elif grant[e, i] >= 0 and (grant[e, i] != path[e, i, 0] or not head[i]):
                grant[e, i] = -1
        asked = np.full(m, math.inf)
        for i in range(m):
            nxt = path[e, i, 0]
            if (present[e, i] and head[i] and grant[e, i] < 0 and not connector[lane[e, i]] and nxt >= 0
                    and connector[nxt]):
                to_line = length[lane[e, i]] - s[e, i]
                if to_line < approach:
                    asked[i] = to_line
        for _ in range(m):  # the nearest to its stop line first
            i = int(np.argmin(asked))
            if asked[i] == math.inf:
                break
            asked[i] = math.inf
            want, free = path[e, i, 0], True
            for j in range(m):
                if j != i and present[e, j] and grant[e, j] >= 0 and conflict[grant[e, j], want]:
                    free = False
            out = path[e, i, 1]
            for j in range(m):  # the exit must have room for one more car
                if out >= 0 and j != i and present[e, j] and lane[e, j] == out and s[e, j] < d0:
                    free = False
            if free:
                grant[e, i] = want
        for i in range(m):
            if not present[e, i]:
                continue
            ahead = (lane[e, i], path[e, i, 0], path[e, i, 1])
            here = -s[e, i]  # where each of the three lanes starts, from the car
            offset = (here, here + length[ahead[0]], here + length[ahead[0]] + (
                length[ahead[1]] if ahead[1] >= 0 else 0.0))
            best, best_v = math.inf, math.nan
            for j in range(m):
                if j == i or not present[e, j]:
                    continue
                for k in range(3):
                    if ahead[k] >= 0 and lane[e, j] == ahead[k]:
                        d = offset[k] + s[e, j]
                        if 0.0 < d < best:
                            best, best_v = d, v[e, j]
                        break
            gap[e, i], lead_v[e, i] = best - car_length, best_v
            d, dv = best, v[e, i] - best_v
            for k in range(1, 3):  # the stop line of the first connector ahead it may not enter
                if ahead[k] < 0:
                    break
                if connector[ahead[k]] and not connector[ahead[k - 1]]:
                    if grant[e, i] != ahead[k]:
                        line = offset[k] - car_length / 2 - MARGIN + d0
                        if line < d:
                            d, dv = line, v[e, i]
                    break
            if v0[e, i] <= 0.0:  # parked
                acc[e, i] = 0.0
            else:
                acc[e, i] = idm_acceleration(v[e, i], v0[e, i], d, dv, a, b, acc_max, d0, time_gap, delta)


@njit(cache=True)
def successor(succ: np.ndarray, lane: int, u: float) -> int:
    """The lane after ``lane`` that a uniform draw ``u`` in [0, 1) picks among its successors (-1: a dead end)."""
    options = 0
    while options < succ.shape[1] and succ[lane, options] >= 0:
        options += 1
    return succ[lane, min(int(u * options), options - 1)] if options > 0 else -1


@njit(cache=True)
def _move(lane, s, v, v0, path, acc, wait, present, length, succ, u, dt):
    """Move the cars (E, N) along their lanes for ``dt`` [s] at their speeds, then change the speeds by ``acc``
    (highway-env's order), in place; at a lane's end the next lane comes from ``path`` and a random successor
    (uniform draws ``u`` (E, N)) joins it. Returns (E, N) bool: the cars that reached a dead end."""
    n_env, n = lane.shape
    gone = np.zeros((n_env, n), np.bool_)
    for e in range(n_env):
        for i in range(n):
            if not present[e, i]:
                continue
            s[e, i] += v[e, i] * dt
            v[e, i] = max(0.0, v[e, i] + acc[e, i] * dt) if v0[e, i] > 0.0 else 0.0
            wait[e, i] = wait[e, i] + dt if v[e, i] < 1e-2 and v0[e, i] > 0.0 else 0.0
            while s[e, i] >= length[lane[e, i]]:
                if path[e, i, 0] < 0:
                    gone[e, i] = True
                    break
                s[e, i] -= length[lane[e, i]]
                lane[e, i], path[e, i, 0] = path[e, i, 0], path[e, i, 1]
                path[e, i, 1] = -1
                if path[e, i, 0] >= 0:
                    path[e, i, 1] = successor(succ, path[e, i, 0], u[e, i])
    return gone


# a car as two boxes, in car lengths: (centre ahead of the car's reference point, half length, half width in car
# widths, bottom, height), and the cabin's glass colour
BODY, CABIN, GLASS = (0.0, 0.5, 0.5, 0.0, 0.2), (-0.06, 0.28, 0.45, 0.2, 0.13), np.array([45, 55, 68], np.uint8)


@functools.lru_cache(maxsize=8)
def _car_shape(length: float, width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The body's and the cabin's centres ahead (2,) and up (2,), and their half extents (2, 3) [m]."""
    ahead = np.array([BODY[0], CABIN[0]]) * length
    z = np.array([BODY[3] + BODY[4] / 2, CABIN[3] + CABIN[4] / 2]) * length
    half = np.array([[p[1] * length, p[2] * width, p[4] / 2 * length] for p in (BODY, CABIN)])
    return ahead, z, half


def car_boxes(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, present: np.ndarray, length: float,
              width: float) -> np.ndarray:
    """Cars at x, y [m], yaw [rad] (E, N), those ``present``, as boxes (E, 2N, 7) [x, y, z, yaw, half extents]: a
    body, then a cabin; absent cars' boxes are empty."""
    ahead, z, half = _car_shape(length, width)
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    boxes = np.empty((*x.shape, 2, 7))
    boxes[..., 0], boxes[..., 1] = x[..., None] + ahead * c, y[..., None] + ahead * s
    boxes[..., 2], boxes[..., 3] = z, yaw[..., None]
    boxes[..., 4:] = half * present[..., None, None]
    return boxes.reshape(len(x), -1, 7)


def box_colours(colour: np.ndarray) -> np.ndarray:
    """The colours (E, 2N, 3) of :func:`car_boxes`' boxes for car bodies of ``colour`` (E, N, 3): cabins of glass."""
    return np.stack([colour, np.broadcast_to(GLASS, colour.shape)], -2).reshape(len(colour), -1, 3)


class Traffic:
    """N cars in each of E envs, and the ego car of each as one more (index N) in the right of way and the
    leaders. State arrays are (E, N + 1); the ego's column is written from the fleet before each update."""

    def __init__(self, scene, route, n: int, n_envs: int, speed: float, length: float, width: float) -> None:
        self.map = lane_map(scene.road, length, width)
        capacity = len(self.map.slot_lane)
        if n > capacity:
            raise ConfigError(f"NerfCity: traffic={n}, expected at most {capacity}: the scene's road lanes hold one "
                              f"car per {self.map.slot:.2f} m ({capacity} in all)")
        self.n, self.speed, self.length, self.width = n, speed, length, width
        self.idm = IDM.scaled(length)
        fastest = speed * (1 + SPEED_SPREAD)  # a car refused this far from its stop line brakes to it in comfort
        self.approach = length / 2 + MARGIN + fastest * self.idm.time_gap / 2 + fastest**2 / (2 * self.idm.b)
        m = self.map
        self.route_ids = np.array([m.ids[idx] for idx in route.lanes], np.int64)
        self.route_start = np.concatenate([[0.0], np.cumsum(m.length[self.route_ids])[:-1]])
        shape = (n_envs, n + 1)
        self.lane, self.grant = np.zeros(shape, np.int64), np.full(shape, -1, np.int64)
        self.path = np.full((*shape, 2), -1, np.int64)
        self.s, self.v, self.v0, self.wait, self.acc, self.gap, self.lead_v = (np.zeros(shape) for _ in range(7))
        self.present = np.zeros(shape, bool)
        self.present[:, n] = True
        self.colour = np.zeros((n_envs, n, 3), np.uint8)
        self.box_colour = np.zeros((n_envs, 2 * n, 3), np.uint8)  # the colours of car_boxes' boxes
        self.x, self.y, self.yaw = (np.zeros((n_envs, n)) for _ in range(3))  # where the cars are, kept by _locate
        self.rngs = [np.random.default_rng(0) for _ in range(n_envs)]

    # -- the ego car's column -----------------------------------------------------------------------------------
    def set_ego(self, route_s: np.ndarray, speed: np.ndarray, target: float) -> None:
        """The ego cars (E,) at ``route_s`` [m] along the route, at ``speed`` [m/s], cruising towards ``target``."""
        n, r = self.n, len(self.route_ids)
        k = np.clip(np.searchsorted(self.route_start, route_s, "right") - 1, 0, r - 1)
        self.lane[:, n], self.s[:, n] = self.route_ids[k], route_s - self.route_start[k]  # update() lapses grants
        for j in (0, 1):
            self.path[:, n, j] = np.where(k + j + 1 < r, self.route_ids[np.minimum(k + j + 1, r - 1)], -1)
        self.v[:, n], self.v0[:, n] = speed, target

    # -- spawning -----------------------------------------------------------------------------------------------
    def reset(self, e: int, rng: np.random.Generator, ego_xy: np.ndarray, placed: tuple = ()) -> None:
        """Respawn env e's cars: ``placed`` ((route distance [m], speed [m/s]), ...) on the route first (speed 0:
        parked), the others at random free slots away from the ego car at ``ego_xy``; draws from ``rng``."""
        self.rngs[e] = np.random.default_rng(rng.integers(2**63))
        self.present[e, :self.n] = False
        self.grant[e] = -1
        for i in range(self.n):
            self.colour[e, i] = PALETTE[self.rngs[e].integers(len(PALETTE))]
            if i < len(placed):
                self._place_on_route(e, i, *placed[i])
            else:
                self._spawn(e, i, ego_xy)
        self.box_colour[e] = box_colours(self.colour[e:e + 1])[0]
        self._locate()

    def _place_on_route(self, e: int, i: int, distance: float, speed: float) -> None:
        k = int(np.clip(np.searchsorted(self.route_start, distance, "right") - 1, 0, len(self.route_ids) - 1))
        r = len(self.route_ids)
        self.lane[e, i], self.s[e, i] = self.route_ids[k], distance - self.route_start[k]
        self.path[e, i] = [self.route_ids[k + j] if k + j < r else -1 for j in (1, 2)]
        self.v[e, i] = self.v0[e, i] = speed
        self.wait[e, i], self.present[e, i] = 0.0, True

    def _spawn(self, e: int, i: int, ego_xy: np.ndarray) -> None:
        """Car i of env e at a random free slot (no car a jam distance ahead or behind in its direction, none nearer
        than a car length) at least ``SPAWN_DISTANCE`` from the ego car (2 car lengths when none is that far);
        absent until one is free."""
        m, rng = self.map, self.rngs[e]
        others = np.flatnonzero(self.present[e, :self.n])
        ox, oy, oh = m.pose(self.lane[e, others], self.s[e, others])
        apart = np.hypot(m.slot_xy[:, :1] - ox, m.slot_xy[:, 1:] - oy)
        same_way = np.cos(m.slot_heading[:, None] - oh) > 0  # the oncoming lane's cars pass a car length away
        free = ~((apart < self.idm.d0) & same_way | (apart < self.length)).any(1)
        to_ego = np.linalg.norm(m.slot_xy - ego_xy, axis=1)
        pick = np.flatnonzero(free & (to_ego > SPAWN_DISTANCE))
        if len(pick) == 0:
            pick = np.flatnonzero(free & (to_ego > 2 * self.length))
        self.present[e, i] = len(pick) > 0
        if len(pick) == 0:
            return
        k = pick[rng.integers(len(pick))]
        jitter = (m.slot - self.idm.d0) / 2
        self.lane[e, i], self.s[e, i] = m.slot_lane[k], m.slot_s[k] + rng.uniform(-jitter, jitter)
        self.v0[e, i] = self.speed * rng.uniform(1 - SPEED_SPREAD, 1 + SPEED_SPREAD)
        self.v[e, i], self.wait[e, i] = self.v0[e, i], 0.0
        nxt = successor(m.succ, m.slot_lane[k], rng.random())
        self.path[e, i] = [nxt, successor(m.succ, nxt, rng.random()) if nxt >= 0 else -1]

    # -- stepping -----------------------------------------------------------------------------------------------
    def update(self) -> None:
        """Grants, leaders and accelerations of every car at the present state (the ego's column set)."""
        q = self.idm
        _update(self.lane, self.s, self.v, self.v0, self.path, self.grant, self.present, self.map.length,
                self.map.connector, self.map.conflict, self.length, self.approach, q.a, q.b, q.acc_max, q.d0,
                q.time_gap, q.delta, self.acc, self.gap, self.lead_v)

    def move(self, dt: float, ego_xy: np.ndarray, active: np.ndarray) -> None:
        """Step the cars of the ``active`` envs (E,) for ``dt`` [s]; respawn those that left or were stuck (away
        from the ego cars at ``ego_xy`` (E, 2))."""
        n = self.n
        u = np.stack([rng.random(n) for rng in self.rngs])
        present = self.present[:, :n] & active[:, None]
        gone = _move(self.lane[:, :n], self.s[:, :n], self.v[:, :n], self.v0[:, :n], self.path[:, :n],
                     self.acc[:, :n], self.wait[:, :n], present, self.map.length, self.map.succ, u, dt)
        self._locate()
        leave = gone | ~self.present[:, :n] & active[:, None]
        if (self.wait[:, :n] > STUCK_TIME).any():
            far = np.hypot(self.x - ego_xy[:, :1], self.y - ego_xy[:, 1:]) > SPAWN_DISTANCE
            leave |= (self.wait[:, :n] > STUCK_TIME) & far
        if leave.any():
            for e, i in zip(*np.nonzero(leave), strict=True):
                self.present[e, i] = False
                self._spawn(int(e), int(i), ego_xy[e])
            self._locate()

    def _locate(self) -> None:
        self.x, self.y, self.yaw = self.map.pose(self.lane[:, :self.n], self.s[:, :self.n])

    def poses(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y [m], yaw [rad] (E, N) of the traffic cars (absent ones too)."""
        return self.x, self.y, self.yaw

    def crashed(self, ego: np.ndarray) -> np.ndarray:
        """(E,) bool: the ego car at ``ego`` (E, 3) [x, y, yaw] touches one of its env's cars."""
        x, y, yaw = self.poses()
        near = (np.hypot(x - ego[:, :1], y - ego[:, 1:2]) < math.hypot(self.length, self.width))
        near &= self.present[:, :self.n]
        if not near.any():
            return np.zeros(len(ego), bool)
        e, i = np.nonzero(near)
        hit = rectangles_overlap(ego[e], np.stack([x[e, i], y[e, i], yaw[e, i]], -1), self.length, self.width)
        out = np.zeros(len(ego), bool)
        out[e[hit]] = True
        return out
