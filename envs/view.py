"""What code outside ``envs/`` may use of a NerfCity env, single or vector (:class:`CityView`), and the copies of
the cars' state it hands out (:class:`CarState`, :class:`TrafficState`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from nerfgym.cameras import Camera
from nerfgym.envs.fleet import Fleet
from nerfgym.envs.scene import Scene
from nerfgym.town.routes import Route


def sub_env(obs: Any, i: int) -> Any:
    """Car i's part of a batched observation (an array or a dict of arrays)."""
    return {k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i]


@dataclass(frozen=True)
class CarState:
    """A copy of every car's state: arrays (N,), N = 1 for :class:`NerfCityEnv`."""

    x: np.ndarray  # [m], world frame
    y: np.ndarray  # [m]
    yaw: np.ndarray  # [rad], from +x, counter-clockwise
    speed: np.ndarray  # [m/s]
    steering: np.ndarray  # [rad], left positive
    distance: np.ndarray  # [m] along the route, at the nearest centre-line point
    cruise: np.ndarray  # [m/s] the speed IDM sets for the next step (with traffic; ``speed`` without)
    pending: np.ndarray  # (N, K, A) the actions given and not yet executed, oldest first (K: the latency in steps)


@dataclass(frozen=True)
class TrafficState:
    """A copy of the other cars' state: arrays (N, M), N envs of M cars each."""

    pose: np.ndarray  # (N, M, 3) [x [m], y [m], yaw [rad]], world frame
    speed: np.ndarray  # [m/s]
    present: np.ndarray  # bool: on the road (a car waits off it until a spawn slot is free)
    colour: np.ndarray  # (N, M, 3) uint8, its body's colour in the pictures and on the map


class CityView:
    """What code outside ``envs/`` may use of a NerfCity env (single or vector): the scene, the route, the
    camera, the cars' state (a copy) and renders at any poses. Reach it through wrappers with
    ``env.unwrapped``."""

    _fleet: Fleet
    _map: Any = None  # the rgb_array map, drawn on the first render

    @property
    def scene(self) -> Scene:
        """The scene folder's road graph, drivable raster, houses and renderers (shared, read-only)."""
        return self._fleet.scene

    @property
    def route(self) -> Route:
        """The route the cars drive: its dense centre line."""
        return self._fleet.route

    @property
    def camera(self) -> Camera:
        """The car camera's intrinsics."""
        return self._fleet.camera

    @property
    def lane_width(self) -> float:
        """Width of the route's lanes [m]."""
        return self._fleet.lane_width

    def car_state(self) -> CarState:
        """Every car's pose, speed, steering and route position now (copies)."""
        f = self._fleet
        return CarState(f.x.copy(), f.y.copy(), f.yaw.copy(), f.speed.copy(), f.steer.copy(), f.s.copy(), f.cruise(),
                        f.real.pending.copy())

    def traffic_state(self) -> TrafficState | None:
        """The other cars now (copies); None without traffic."""
        t = self._fleet.traffic
        if t is None:
            return None
        return TrafficState(np.stack(t.poses(), -1), t.v[:, :t.n].copy(), t.present[:, :t.n].copy(), t.colour.copy())

    def camera_poses(self, poses: np.ndarray | None = None) -> np.ndarray:
        """(N, 4, 4) c2w of the cameras of cars at ``poses`` (N, 3) [x, y, yaw] (default: the cars now)."""
        return self._fleet.camera_poses(poses)

    def views(self, poses: np.ndarray, renderer: str | None = None, batch: int = 64,
              offsets: np.ndarray | None = None) -> np.ndarray:
        """Camera images (N, H, W, 3) uint8 of cars at ``poses`` (N, 3) [x, y, yaw], rendered ``batch`` at a
        time by the env's renderer or the scene's ``renderer`` (:data:`~nerfgym.envs.config.RENDERERS`); with
        ``offsets`` (N, 3), each camera moved up [m], pitched up and rolled [rad] (the car's suspension). The scene
        alone: the other cars of ``traffic`` are not drawn."""
        return self._fleet.views(poses, renderer, batch, offsets)

    def _map_frame(self, i: int, obs: Any) -> np.ndarray:
        """The ``rgb_array`` frame of car i, whose observation is ``obs`` (an image or a dict)."""
        from nerfgym.envs.viz import MapView

        if self._map is None:
            self._map = MapView(self.scene, self.route)
        f, c = self._fleet, self._fleet.config
        view = obs["rgb"] if isinstance(obs, dict) else obs
        others, traffic = None, self.traffic_state()
        if traffic is not None:
            here = traffic.present[i]
            others = (traffic.pose[i][here], traffic.colour[i][here])
        return self._map.frame(np.array([f.x[i], f.y[i], f.yaw[i]]), view, c.car_length, c.car_width, others)
