"""The road network as arrays for the traffic's kernels: every lane sampled along its centre line, its
successors, which connectors inside an intersection cross, and the slots cars are spawned in; and the cars'
rectangle test."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from nerfgym.envs.car import footprint
from nerfgym.envs.flow import IDM
from nerfgym.town.roads import PolylineLane, is_road_segment, lane_indices

# at scale 1, times the scene's scale
SPACING = 0.01  # [m] between a lane's sample points
SPARE = 0.02  # [m] two cars' bodies on crossing connectors must keep this far apart


@dataclass(frozen=True)
class LaneMap:
    """A road network as arrays: lane ``i`` is points ``xy[start[i]:start[i] + count[i]]`` (every ``spacing`` m)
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
    spacing: float

    def pose(self, lane: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y [m], heading [rad] of points ``s`` [m] along lanes ``lane`` (same shapes)."""
        k = self.start[lane] + np.minimum(np.maximum((s / self.spacing).astype(np.int64), 0), self.count[lane] - 1)
        return self.xy[k, 0], self.xy[k, 1], self.heading[k]


@functools.lru_cache(maxsize=8)
def lane_map(net, length: float, width: float, scale: float) -> LaneMap:
    """The :class:`LaneMap` of road network ``net`` of ``scale`` for cars of ``length`` x ``width`` [m] (built
    once)."""
    spacing, spare = SPACING * scale, SPARE * scale
    index = lane_indices(net)
    ids = {idx: i for i, idx in enumerate(index)}
    lanes = [net.get_lane(idx) for idx in index]
    lengths = np.array([lane.length for lane in lanes])
    xy, heading, count = [], [], []
    for lane in lanes:
        p, h = centre(lane, np.arange(0.0, lane.length + spacing / 2, spacing))
        xy.append(p)
        heading.append(h)
        count.append(len(h))
    succ_lists = [[ids[(idx[1], v, k)] for v in sorted(net.graph.get(idx[1], {}))
                   for k in range(len(net.graph[idx[1]][v]))] for idx in index]
    succ = np.full((len(index), max(1, max(map(len, succ_lists)))), -1, np.int64)
    for i, nxt in enumerate(succ_lists):
        succ[i, :len(nxt)] = nxt
    connector = np.array([not is_road_segment(idx) for idx in index])
    conflict = _conflicts(index, lanes, connector, length, width, spare)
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
                   slot_heading, slot, spacing)


def centre(lane, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 2) [m] and headings (N,) [rad] along ``lane``'s centre line at ``s`` (N,) [m]: at once for a map's
    :class:`PolylineLane`, one by one for highway-env's lanes."""
    if isinstance(lane, PolylineLane):
        return lane.centre(s)
    return np.array([lane.position(v, 0.0) for v in s]).reshape(-1, 2), np.array([lane.heading_at(v) for v in s])


def _conflicts(index, lanes, connector, length: float, width: float, spare: float) -> np.ndarray:
    """(L, L) bool: two connectors of one intersection along which two cars' bodies (``length`` x ``width`` [m],
    with ``spare`` [m] to spare) can touch; every connector conflicts with itself."""
    conflict = np.zeros((len(index), len(index)), bool)
    junction: dict[str, list[int]] = {}
    for i, idx in enumerate(index):
        if connector[i]:
            junction.setdefault(idx[0].split(">")[1].split(":")[0], []).append(i)
    step = length / 4
    for members in junction.values():  # every pair of samples of the junction's connectors, tested at once
        poses, owners = [], []
        for i in members:
            s = np.linspace(0.0, lanes[i].length, max(2, int(np.ceil(lanes[i].length / step)) + 1))
            poses.append(np.column_stack(centre(lanes[i], s)))
            owners += [i] * len(s)
        pose, owner = np.concatenate(poses), np.array(owners)
        a, b = np.triu_indices(len(pose))
        touch = rectangles_overlap(pose[a], pose[b], length + spare, width + spare)
        conflict[owner[a[touch]], owner[b[touch]]] = True
        conflict[owner[b[touch]], owner[a[touch]]] = True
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
