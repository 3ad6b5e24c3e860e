"""The traffic's flow, as numba kernels over every car of every env: highway-env's Intelligent Driver Model, the
right of way at intersections, and moving the cars along their lanes.

highway-env's ``IDMVehicle`` is the model and the oracle (its constants, scaled to the car's size; the tests compare
the accelerations), not the code that runs: 8 of its vehicles cost 10.5 ms a step on 2 cores, six times a
traffic-free env step (``benchmarks/bench_traffic.py``), so these kernels step every car of every env at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from numba import njit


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


@njit(cache=True)
def next_stop(lane: int, s: float, path: np.ndarray, length: np.ndarray, connector: np.ndarray) -> tuple[int, float]:
    """The first connector among a car's next two lanes ``path`` that a road lane leads into, and how far its start
    lies ahead of the car at ``s`` [m] along ``lane`` (-1, inf: none)."""
    before, to_start = lane, length[lane] - s
    for k in range(2):
        nxt = path[k]
        if nxt < 0:
            break
        if connector[nxt] and not connector[before]:
            return nxt, to_start
        before, to_start = nxt, to_start + length[nxt]
    return -1, math.inf


@njit(cache=True)
def right_of_way(lane, s, v, v0, path, grant, present, length, connector, conflict, car_length, margin, approach,
                 a, b, acc_max, d0, time_gap, delta, acc, gap, lead_v):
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
        want, to_line = np.full(m, -1, np.int64), np.full(m, math.inf)  # each car's next stop line, once
        for i in range(m):
            want[i], to_line[i] = next_stop(lane[e, i], s[e, i], path[e, i], length, connector)
        asked = np.full(m, math.inf)
        for i in range(m):  # a grant lapses for a connector no longer the next to ask for, or behind another car
            if present[e, i] and connector[lane[e, i]] and grant[e, i] == lane[e, i]:
                pass  # entered on its grant: it holds that connector by being on it, and may ask for the next
            elif grant[e, i] >= 0 and (grant[e, i] != want[i] or not head[i]):
                grant[e, i] = -1
            # a car on a connector may ask too: the road piece after it can be shorter than the car (two of a
            # map's intersections a metre apart), and its stop line then lies behind the car's front
            if present[e, i] and head[i] and want[i] >= 0 and grant[e, i] != want[i] and to_line[i] < approach:
                asked[i] = to_line[i]
        for _ in range(m):  # the nearest to its stop line first
            i = int(np.argmin(asked))
            if asked[i] == math.inf:
                break
            asked[i] = math.inf
            free = True
            for j in range(m):  # held by a grant, or by a car on it
                if j != i and present[e, j] and (grant[e, j] >= 0 and conflict[grant[e, j], want[i]]
                                                 or connector[lane[e, j]] and conflict[lane[e, j], want[i]]):
                    free = False
            out = path[e, i, 1] if want[i] == path[e, i, 0] else -1
            for j in range(m):  # the exit must have room for one more car
                if out >= 0 and j != i and present[e, j] and lane[e, j] == out and s[e, j] < d0:
                    free = False
            if free:
                grant[e, i] = want[i]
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
            if want[i] >= 0 and grant[e, i] != want[i]:  # the stop line of the first connector ahead it may not enter
                line = to_line[i] - car_length / 2 - margin + d0
                if line < d:
                    d, dv = line, v[e, i]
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
def move(lane, s, v, v0, path, acc, wait, present, length, succ, u, dt):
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
