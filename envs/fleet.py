"""The simulation under NerfCity-v0: N cars on one route of one scene, stepped and rendered in one call.

Reads a ``CityConfig`` and the scene folder it names (``scene.py``); holds every car's state (pose, speed,
steering, route position), steps it with highway-env's bicycle model (``car.py``) through the real car's
imperfections (``realcar.py``), tracks progress along the route, ends episodes (off the road, off the
route, into a house, at the route's end), scores the step (``reward.py``) and renders every car's camera.
Private to ``envs/``: the env classes in ``city.py`` wrap it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from gymnasium import spaces

from nerfgym.cameras import offset_c2w
from nerfgym.envs.car import bicycle_step, car_boxes, footprint
from nerfgym.envs.config import CityConfig
from nerfgym.envs.control import decode_action, encode_action, lookahead_at, pure_pursuit, steer_toward
from nerfgym.envs.realcar import RealCar, RealCarEffects
from nerfgym.envs.reset_options import OptionLimits, ResetOptions, check_start
from nerfgym.envs.reward import reward
from nerfgym.envs.scene import load_scene
from nerfgym.envs.traffic import Traffic
from nerfgym.errors import ConfigError
from nerfgym.render.boxes import draw_boxes
from nerfgym.town.routes import Route, default_route, wrap_angle


class Fleet:
    """N cars on one route of one scene: the state, the dynamics, the rewards and one batched render.

    Both ``NerfCityEnv`` (N = 1) and ``NerfCityVectorEnv`` run on it, so a vector env's sub-env i and a
    single env given the same seed and actions produce the same observations. State arrays are (N,):
    ``x``, ``y`` [m] world frame, ``yaw`` [rad], ``speed`` [m/s], ``steer`` [rad, left positive], ``s`` [m]
    along the route at centre-line point ``idx``, ``lateral`` [m, left positive] from it.
    """

    def __init__(self, config: CityConfig, n: int) -> None:
        self.scene = load_scene(config.scene)
        config = config.at_scene(self.scene.scale, self.scene.car)  # the car's and the scale's defaults filled
        if config.route is None:
            found = default_route(self.scene.road)
            config = replace(config, route=found if isinstance(found, str) else tuple(found))
        self.config, self.n = config, n
        self.renderer = self.scene.renderer(config.renderer)
        if config.renderer == "surface" and config.device != "cpu":
            from nerfgym.render.surface import TorchSurfaceRenderer, resolve_device

            device = resolve_device(config.device)
            if device != "cpu":
                self.renderer = TorchSurfaceRenderer(self.renderer, device)
        self.route = Route.build(self.scene.road, config.route if isinstance(config.route, str) else list(config.route))
        self.limits = OptionLimits(self.route.name, self.route.length, config.offroad_lateral, self.scene.bounds,
                                   config.traffic)
        self.start = check_start(config.start, self.limits, "NerfCity: start")
        self.car_camera = config.car_camera
        self.camera = self.car_camera.intrinsics(config.width, config.height)
        self.lane_width = float(self.scene.road.get_lane(self.route.lanes[0]).width)
        if config.car_width >= self.lane_width:
            raise ConfigError(f"NerfCity: car {config.car!r} is {config.car_width:g} m wide, wider than the route's "
                              f"{self.lane_width:g} m lanes (scene scale {self.scene.scale:g}); pick a smaller car "
                              f"(car=...) or car_width")
        self.reach = 1.5 * max(config.speed, config.max_speed) * config.dt  # [m] the most a car drives in a step
        z = np.zeros(n)
        self.x, self.y, self.yaw, self.speed, self.steer, self.s, self.lateral = (z.copy() for _ in range(7))
        self.idx = np.zeros(n, np.int64)
        self.real = RealCarEffects(RealCar.of(config), n, self.action_space().shape[0], config.dt)
        self.traffic = Traffic(self.scene, self.route, config.traffic, n, config.traffic_speed, config.car_length,
                               config.car_width, self.scene.scale) if config.traffic else None

    def action_space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (1 if self.config.control == "steer" else 2,), np.float32)

    def observation_space(self) -> spaces.Space:
        c = self.config
        rgb = spaces.Box(0, 255, (c.height, c.width, 3), np.uint8)
        if not (c.depth or c.state):
            return rgb
        parts: dict[str, spaces.Space] = {"rgb": rgb}
        if c.depth:
            parts["depth"] = spaces.Box(0, 255, (c.height, c.width, 1), np.uint8)
        if c.state:
            parts["state"] = spaces.Box(np.array([0.0, -c.max_steer], np.float32),
                                        np.array([max(c.max_speed, c.speed), c.max_steer], np.float32))
        return spaces.Dict(parts)

    def reset(self, i: int, rng: np.random.Generator, options: ResetOptions) -> None:
        """Put car i at its start, drawing from ``rng``, and respawn its traffic (``options.cars`` first)."""
        c = self.config
        self.speed[i], self.steer[i] = c.speed if c.control == "steer" else 0.5 * (c.min_speed + c.max_speed), 0.0
        self.real.reset(i, rng)
        self._place(i, rng, options)
        if self.traffic is not None:
            self.traffic.reset(i, rng, np.array([self.x[i], self.y[i]]), options.cars)
            self._traffic_update()

    def _place(self, i: int, rng: np.random.Generator, options: ResetOptions) -> None:
        """Car i at ``options.pose``, or ``options.start`` metres along the route (default: the config's ``start``),
        ``options.offset`` (or a random offset) from the centre line."""
        c = self.config
        if options.pose is not None:
            x, y, yaw = options.pose
            self.x[i], self.y[i], self.yaw[i] = x, y, yaw
            idx, lat = self.route.project(np.array([[x, y]]))
            self.idx[i], self.s[i], self.lateral[i] = idx[0], self.route.s[idx[0]], lat[0]
            return
        start = self.start if options.start is None else options.start
        s = rng.uniform(0.0, 0.8 * self.route.length) if start == "random" else float(start)
        lateral, dyaw = rng.normal(0.0, 1.0, 2) * (c.start_lateral, c.start_heading)
        if options.offset is not None:
            lateral, dyaw = options.offset
        (p,), (h,) = self.route.offset(np.array([s]), np.array([lateral]))
        self.x[i], self.y[i] = p
        self.yaw[i] = h + dyaw
        self.idx[i] = min(int(np.searchsorted(self.route.s, s)), len(self.route.s) - 1)
        self.s[i], self.lateral[i] = s, lateral

    def step(self, action: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        """Apply actions (N, A) to the ``active`` cars. Returns reward (N,), terminated (N,) and info arrays."""
        c = self.config
        a = np.asarray(action, dtype=np.float64).reshape(self.n, -1)
        if a.shape[1] != (1 if c.control == "steer" else 2):
            raise ValueError(f"NerfCity step: action has shape {np.shape(action)}, expected {self.action_space().shape}"
                             f" per env (control={c.control!r})")
        if not np.isfinite(a).all():
            raise ValueError(f"NerfCity step: action {np.asarray(action).tolist()} contains NaN or infinity")
        a = np.clip(a, -1.0, 1.0)  # out-of-range actions are clipped
        target, speed = decode_action(c, self.real.delay(a))
        target = self.real.steering(target)
        steer = np.where(active, steer_toward(c, self.steer, target), self.steer)
        if speed is not None:
            self.speed = np.where(active, speed, self.speed)
        driven = np.where(active, self.real.speed(self.speed), 0.0)
        x, y, yaw = bicycle_step(self.x, self.y, self.yaw, driven, steer, c.dt, c.wheelbase)
        self.real.moved(self.yaw, yaw)
        self.x, self.y, self.yaw, self.steer = x, y, yaw, steer
        if self.traffic is not None:  # every car moves at the speed it had, then its IDM acceleration applies
            self.traffic.move(c.dt, np.stack([x, y], -1), active)
            if speed is None:
                self.speed = np.where(active, self.cruise(), self.speed)
        old_s = self.s
        self.idx, self.lateral = self.route.project(np.stack([x, y], -1), self.idx, self.reach)
        self.s = self.route.s[self.idx]
        off_road, off_route, collision = self._ends()
        arrived = self.s >= self.route.length - 1e-6
        off_road &= ~arrived  # a step past a dead end's last metre still arrives
        crash = off_road | off_route | collision
        crashed = None
        if self.traffic is not None:
            self._traffic_update()
            crashed = self.traffic.crashed(np.stack([self.x, self.y, self.yaw], -1))
            crash = crash | crashed
        success = arrived & ~crash
        r = reward(c, self.s - old_s, self.lateral, self.heading_error(), crash, self.lane_width)
        info = self.info()
        info.update(off_road=off_road, off_route=off_route, collision=collision, is_success=success)
        if crashed is not None:
            info["crashed"] = crashed
        return np.where(active, r, 0.0), (crash | success) & active, info

    def _traffic_update(self) -> None:
        """The traffic's right of way, leaders and accelerations, the ego cars where they are now."""
        assert self.traffic is not None
        self.traffic.set_ego(self.s, self.speed, self.config.speed)
        self.traffic.update()

    def cruise(self) -> np.ndarray:
        """(N,) [m/s] the speed the cruise control (IDM) sets for the next step; ``speed`` without traffic."""
        if self.traffic is None:
            return np.full(self.n, self.config.speed)
        return np.maximum(0.0, self.speed + self.traffic.acc[:, -1] * self.config.dt)

    def _ends(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N,) bool each: the car's centre is off the drivable surface; farther than ``offroad_lateral`` from the
        route's centre line (it took another street); its body touches a house."""
        c = self.config
        corners = footprint(self.x, self.y, self.yaw, c.car_length, c.car_width).reshape(-1, 2)
        off_road = ~self.scene.on_road(np.stack([self.x, self.y], -1))
        off_route = np.abs(self.lateral) > c.offroad_lateral
        collision = self.scene.in_house(corners).reshape(self.n, 4).any(1)
        return off_road, off_route, collision

    def heading_error(self) -> np.ndarray:
        """(N,) [rad] the body's yaw against the route's heading there, wrapped to [-pi, pi)."""
        return wrap_angle(self.yaw - np.interp(self.s, self.route.s, self.route.heading))

    def expert_action(self) -> np.ndarray:
        """(N, A) float32: the pure-pursuit expert's action at the current states."""
        c = self.config
        cruise = self.cruise()
        steer = pure_pursuit(self.route, self.s, np.stack([self.x, self.y], -1), self.yaw,
                             lookahead_at(c, c.lookahead, cruise), c.wheelbase)
        return encode_action(c, steer, cruise)

    def info(self) -> dict[str, np.ndarray]:
        info = {"lateral_error": self.lateral.copy(), "heading_error": self.heading_error(),
                "progress": self.s / self.route.length, "distance": self.s.copy(),
                "pose": np.stack([self.x, self.y, self.yaw], -1), "speed": self.speed.copy(),
                "steering": self.steer.copy(), "expert_action": self.expert_action()}
        if self.traffic is not None:
            info.update(gap=self.traffic.gap[:, -1].copy(), lead_speed=self.traffic.lead_v[:, -1].copy())
        return info

    def camera_poses(self, poses: np.ndarray | None = None) -> np.ndarray:
        """(N, 4, 4) c2w of the cameras of cars at ``poses`` (N, 3) [x, y, yaw] (default: the fleet's)."""
        x, y, yaw = (self.x, self.y, self.yaw) if poses is None else np.asarray(poses).T
        return self.car_camera.c2w(x, y, yaw)

    def views(self, poses: np.ndarray, renderer: str | None = None, batch: int = 64,
              offsets: np.ndarray | None = None) -> np.ndarray:
        """Camera images (N, H, W, 3) uint8 of cars at ``poses`` (N, 3), rendered ``batch`` at a time by the
        fleet's renderer or the scene's ``renderer`` (:data:`~nerfgym.envs.config.RENDERERS`), each camera moved
        by ``offsets`` (N, 3) when given (:func:`~nerfgym.cameras.offset_c2w`)."""
        r = self.renderer if renderer is None else self.scene.renderer(renderer)
        c2w = self.camera_poses(poses)
        if offsets is not None:
            c2w = offset_c2w(c2w, offsets)
        return np.concatenate([r.render(c2w[a:a + batch], self.camera)[0] for a in range(0, len(c2w), batch)])

    def car_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """The other cars as boxes (N, B, 7) and their colours (N, B, 3) (:func:`~nerfgym.render.boxes.draw_boxes`)."""
        assert self.traffic is not None
        t = self.traffic
        return car_boxes(*t.poses(), t.present[:, :t.n], self.config.car_length, self.config.car_width), t.box_colour

    def observe(self) -> Any:
        """Every car's observation, rendered in one call: (N, H, W, 3) uint8, or a dict of (N, ...) arrays."""
        c = self.config
        c2w = self.camera_poses()
        rgb, depth = self.renderer.render(c2w, self.camera)
        if self.traffic is not None:
            draw_boxes(rgb, depth, c2w, self.camera, *self.car_boxes())
        if self.real.on_camera:
            rgb = self.real.camera(rgb, self.camera.fx)
        if not (c.depth or c.state):
            return rgb
        obs = {"rgb": rgb}
        if c.depth:
            obs["depth"] = depth_image(depth, c.max_depth)
        if c.state:
            obs["state"] = np.stack([self.speed, self.steer], -1).astype(np.float32)
        return obs


def depth_image(depth: np.ndarray, max_depth: float) -> np.ndarray:
    """Depth (..., H, W) [m] -> (..., H, W, 1) uint8, 255 at ``max_depth`` or beyond (and the sky).

    An image, so that SB3's image extractors take it: metres = value / 255 * max_depth.
    """
    return (np.minimum(depth, max_depth) * (255.0 / max_depth) + 0.5).astype(np.uint8)[..., None]
