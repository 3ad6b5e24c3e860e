"""NerfCity-v0: drive a 1/10-scale car along a route through a town seen through a radiance field."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from nerfgym.cameras import Camera
from nerfgym.envs.car import bicycle_step, footprint
from nerfgym.envs.config import CityConfig
from nerfgym.envs.control import decode_action, encode_action, pure_pursuit
from nerfgym.envs.scene import Scene, load_scene
from nerfgym.errors import ConfigError
from nerfgym.town.routes import Route, wrap_angle


class Fleet:
    """N cars on one route of one scene: the state, the dynamics, the rewards and one batched render.

    Both :class:`NerfCityEnv` (N = 1) and :class:`NerfCityVectorEnv` run on it, so a vector env's
    sub-env i and a single env given the same seed and actions produce the same observations.
    """

    def __init__(self, config: CityConfig, n: int) -> None:
        self.config, self.n = config, n
        self.scene = load_scene(config.scene)
        self.renderer = self.scene.renderer(config.renderer)
        if config.renderer == "field" and config.device != "cpu":
            from nerfgym.render.surface import TorchSurfaceRenderer, resolve_device

            device = resolve_device(config.device)
            if device != "cpu":
                self.renderer = TorchSurfaceRenderer(self.renderer, device)
        self.route = Route.build(self.scene.road, config.route if isinstance(config.route, str) else list(config.route))
        self.car_camera = config.car_camera
        self.camera = self.car_camera.intrinsics(config.width, config.height)
        self.lane_width = float(self.scene.road.get_lane(self.route.lanes[0]).width)
        z = np.zeros(n)
        self.x, self.y, self.yaw, self.speed, self.steer, self.s, self.lateral = (z.copy() for _ in range(7))
        self.idx = np.zeros(n, np.int64)
        # the real car's imperfections (CityConfig.latency ... motion_blur): each car's generator, its commands
        # not yet executed, its camera's log gain and its yaw rate
        self.rngs = [np.random.default_rng(0) for _ in range(n)]
        self.pending = np.zeros((n, round(config.latency / config.dt), self.action_space().shape[0]))
        self.gain, self.yaw_rate = z.copy(), z.copy()

    # -- spaces ------------------------------------------------------------------------------------------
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

    # -- reset and step ------------------------------------------------------------------------------------
    def reset(self, i: int, rng: np.random.Generator, options: dict | None) -> None:
        """Put car i at its start: ``options`` may give "start" (distance along the route [m]), "offset"
        ((lateral [m], heading [rad]) from the centre line there) or "pose" ((x, y, yaw) in the world)."""
        c, options = self.config, dict(options or {})
        unknown = set(options) - {"start", "offset", "pose"}
        if unknown:
            raise ConfigError(f"NerfCity reset: unknown option(s) {sorted(unknown)}; "
                              "expected 'start', 'offset', 'pose'")
        self.speed[i], self.steer[i] = c.speed if c.control == "steer" else 0.5 * (c.min_speed + c.max_speed), 0.0
        self.rngs[i], self.pending[i], self.yaw_rate[i] = rng, 0.0, 0.0  # pending: straight on, mid speed
        self.gain[i] = rng.normal(0.0, c.exposure) if c.exposure else 0.0
        if "pose" in options:
            x, y, yaw = (float(v) for v in options["pose"])
            self.x[i], self.y[i], self.yaw[i] = x, y, yaw
            idx, lat = self.route.project(np.array([[x, y]]))
            self.idx[i], self.s[i], self.lateral[i] = idx[0], self.route.s[idx[0]], lat[0]
            return
        start = options.get("start", c.start)
        if start == "random":
            s = rng.uniform(0.0, 0.8 * self.route.length)
        elif isinstance(start, (int, float)) and 0 <= start <= self.route.length:
            s = float(start)
        else:
            raise ConfigError(f"NerfCity reset: start={start!r}, expected 'random' or a distance in "
                              f"[0, {self.route.length:.2f}] m along route {self.route.name!r}")
        lateral, dyaw = rng.normal(0.0, 1.0, 2) * (c.start_lateral, c.start_heading)
        if "offset" in options:
            lateral, dyaw = (float(v) for v in options["offset"])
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
        if self.pending.shape[1]:  # latency: this step executes the command given that many steps ago
            a, self.pending = self.pending[:, 0], np.concatenate([self.pending[:, 1:], a[:, None]], 1)
        target, speed = decode_action(c, a)
        if c.steer_bias or c.steer_noise:
            target = target + c.steer_bias + c.steer_noise * self._normal()
        limit = c.steer_rate * c.dt
        steer = np.where(active, self.steer + np.clip(target - self.steer, -limit, limit), self.steer)
        if speed is not None:
            self.speed = np.where(active, speed, self.speed)
        driven = self.speed * (1.0 + c.speed_noise * self._normal()) if c.speed_noise else self.speed
        x, y, yaw = bicycle_step(self.x, self.y, self.yaw, np.where(active, driven, 0.0), steer, c.dt, c.wheelbase)
        self.yaw_rate = wrap_angle(yaw - self.yaw) / c.dt
        if c.exposure:  # auto-exposure: an AR(1) log gain, 2 s time constant, stationary std c.exposure
            keep = np.exp(-c.dt / 2.0)
            self.gain = keep * self.gain + np.sqrt(1.0 - keep**2) * c.exposure * self._normal()
        self.x, self.y, self.yaw, self.steer = x, y, yaw, steer
        old_s = self.s
        self.idx, self.lateral = self.route.project(np.stack([x, y], -1), self.idx)
        self.s = self.route.s[self.idx]
        xy = np.stack([x, y], -1)
        corners = footprint(x, y, yaw, c.car_length, c.car_width).reshape(-1, 2)
        off_road = ~self.scene.on_road(xy)
        off_route = np.abs(self.lateral) > c.max_lateral
        collision = self.scene.in_house(corners).reshape(self.n, 4).any(1)
        crash = off_road | off_route | collision
        success = (self.s >= self.route.length - 1e-6) & ~crash
        heading_error = self.heading_error()
        reward = ((self.s - old_s) / (c.speed * c.dt) - c.lateral_weight * (self.lateral / self.lane_width) ** 2
                  - c.heading_weight * heading_error**2 - c.crash_penalty * crash)
        terminated = crash | success
        info = self.info()
        info.update(off_road=off_road, off_route=off_route, collision=collision, is_success=success)
        return np.where(active, reward, 0.0), terminated & active, info

    def heading_error(self) -> np.ndarray:
        return wrap_angle(self.yaw - np.interp(self.s, self.route.s, self.route.heading))

    def expert_action(self) -> np.ndarray:
        """(N, A) float32: the pure-pursuit expert's action at the current states."""
        c = self.config
        steer = pure_pursuit(self.route, self.s, np.stack([self.x, self.y], -1), self.yaw, c.lookahead, c.wheelbase)
        return encode_action(c, steer)

    def info(self) -> dict[str, np.ndarray]:
        return {"lateral_error": self.lateral.copy(), "heading_error": self.heading_error(),
                "progress": self.s / self.route.length, "distance": self.s.copy(),
                "pose": np.stack([self.x, self.y, self.yaw], -1), "speed": self.speed.copy(),
                "steering": self.steer.copy(), "expert_action": self.expert_action()}

    # -- observations --------------------------------------------------------------------------------------
    def camera_poses(self, poses: np.ndarray | None = None) -> np.ndarray:
        """(N, 4, 4) c2w of the cameras of cars at ``poses`` (N, 3) [x, y, yaw] (default: the fleet's)."""
        x, y, yaw = (self.x, self.y, self.yaw) if poses is None else np.asarray(poses).T
        return self.car_camera.c2w(x, y, yaw)

    def views(self, poses: np.ndarray, renderer: str | None = None, batch: int = 64) -> np.ndarray:
        """Camera images (N, H, W, 3) uint8 of cars at ``poses`` (N, 3), rendered ``batch`` at a time by the
        fleet's renderer or the scene's ``renderer`` (:data:`~nerfgym.envs.config.RENDERERS`)."""
        r = self.renderer if renderer is None else self.scene.renderer(renderer)
        c2w = self.camera_poses(poses)
        return np.concatenate([r.render(c2w[a:a + batch], self.camera)[0] for a in range(0, len(c2w), batch)])

    def observe(self) -> Any:
        """Every car's observation, rendered in one call: (N, H, W, 3) uint8, or a dict of (N, ...) arrays."""
        c = self.config
        rgb, depth = self.renderer.render(self.camera_poses(), self.camera)
        if c.camera_noise or c.exposure or c.motion_blur:
            rgb = self._camera_effects(rgb)
        if not (c.depth or c.state):
            return rgb
        obs = {"rgb": rgb}
        if c.depth:
            obs["depth"] = depth_image(depth, c.max_depth)
        if c.state:
            obs["state"] = np.stack([self.speed, self.steer], -1).astype(np.float32)
        return obs

    def _normal(self) -> np.ndarray:
        """(N,) one standard normal draw per car, each from its own generator."""
        return np.array([r.standard_normal() for r in self.rngs])

    def _camera_effects(self, rgb: np.ndarray) -> np.ndarray:
        """The real camera's images (N, H, W, 3) uint8 from the renders ``rgb``: motion blur by the yaw rate,
        the auto-exposure's gain, sensor noise."""
        import cv2

        c, out = self.config, np.empty_like(rgb)
        for i, image in enumerate(rgb):
            im = image.astype(np.float32)
            smear = round(abs(self.yaw_rate[i]) * c.motion_blur * self.camera.fx)  # [px] the image moves
            if smear >= 1:
                im = cv2.blur(im, (smear + 1, 1))
            im = im * np.exp(self.gain[i])
            if c.camera_noise:
                im = im + self.rngs[i].normal(0.0, c.camera_noise, im.shape)
            out[i] = np.clip(im + 0.5, 0, 255).astype(np.uint8)
        return out


def depth_image(depth: np.ndarray, max_depth: float) -> np.ndarray:
    """Depth (..., H, W) [m] -> (..., H, W, 1) uint8, 255 at ``max_depth`` or beyond (and the sky).

    An image, so that SB3's image extractors take it: metres = value / 255 * max_depth.
    """
    return (np.minimum(depth, max_depth) * (255.0 / max_depth) + 0.5).astype(np.uint8)[..., None]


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
        return CarState(f.x.copy(), f.y.copy(), f.yaw.copy(), f.speed.copy(), f.steer.copy(), f.s.copy())

    def camera_poses(self, poses: np.ndarray | None = None) -> np.ndarray:
        """(N, 4, 4) c2w of the cameras of cars at ``poses`` (N, 3) [x, y, yaw] (default: the cars now)."""
        return self._fleet.camera_poses(poses)

    def views(self, poses: np.ndarray, renderer: str | None = None, batch: int = 64) -> np.ndarray:
        """Camera images (N, H, W, 3) uint8 of cars at ``poses`` (N, 3) [x, y, yaw], rendered ``batch`` at a
        time by the env's renderer or the scene's ``renderer`` (:data:`~nerfgym.envs.config.RENDERERS`)."""
        return self._fleet.views(poses, renderer, batch)

    def _map_frame(self, i: int, obs: Any) -> np.ndarray:
        """The ``rgb_array`` frame of car i, whose observation is ``obs`` (an image or a dict)."""
        from nerfgym.envs.viz import MapView

        if self._map is None:
            self._map = MapView(self.scene, self.route)
        f, c = self._fleet, self._fleet.config
        view = obs["rgb"] if isinstance(obs, dict) else obs
        return self._map.frame(np.array([f.x[i], f.y[i], f.yaw[i]]), view, c.car_length, c.car_width)


class NerfCityEnv(CityView, gym.Env):
    """Drive a car along a route through a town, seeing street-level views rendered from a radiance field.

    The field was fitted to aerial images of the town only. ``gym.make("NerfCity-v0")`` drives the
    default town that ships with nerfgym; ``renderer="reference"`` swaps the field for the reference
    town itself (the "real world" policies are deployed in).

    ## Action space
    ``Box(-1, 1, (1,), float32)``: steering, +1 = ``max_steer`` to the left. With
    ``control="steer_speed"``, ``Box(-1, 1, (2,), float32)``: steering and speed (-1 = ``min_speed``,
    +1 = ``max_speed``). Out-of-range actions are clipped to [-1, 1]; NaN or infinite actions raise
    ``ValueError``. The steering angle follows the command at most ``steer_rate`` rad/s.

    ## Observation space
    The car's camera image, ``Box(0, 255, (64, 64, 3), uint8)`` (HWC RGB; ``width``, ``height``, ``hfov``,
    ``camera_height``, ``camera_pitch`` configure it). With ``depth=True`` and/or ``state=True`` a
    ``Dict`` with "rgb", "depth" ``(H, W, 1)`` uint8 (metres = value / 255 * ``max_depth``, the sky
    reads 255; an image, as SB3's extractors expect) and "state" [speed m/s, steering rad] float32.

    ## Dynamics
    highway-env's kinematic bicycle model (:func:`nerfgym.envs.car.bicycle_step`) with a 0.33 m
    wheelbase, stepped every ``dt`` = 0.1 s at ``speed`` = 0.5 m/s.

    ## Reward
    Progress along the route, in units of the distance driven per step at ``speed`` (about +1 per
    step on the centre line), minus ``lateral_weight * (lateral error / lane width)^2``, minus
    ``heading_weight * heading error^2``, minus ``crash_penalty`` on leaving the road or the route,
    or hitting a house.

    ## Episode end
    Terminated when the car's centre leaves the drivable surface, or gets farther than
    ``max_lateral`` (0.7 m) from the route's centre line (it took another street), its body touches
    a house, or it reaches the end of the route (``info["is_success"]``). Truncated by the registered time limit
    (1000 steps).

    ## Info
    ``lateral_error`` [m, left positive], ``heading_error`` [rad], ``progress`` (fraction of the route),
    ``distance`` [m along the route], ``pose`` (x, y, yaw), ``speed`` [m/s], ``steering`` [rad],
    ``expert_action`` (the pure-pursuit expert's action here), and after a step ``off_road``,
    ``off_route``, ``collision``, ``is_success``.

    ## For agents and experiments
    ``env.unwrapped`` gives the scene, the route, the camera, a copy of the car's state
    (``car_state()``) and renders at any poses (``views(poses, renderer)``, ``camera_poses(poses)``),
    see :class:`CityView`. ``reset(options={"pose": ...})`` places the car.

    ## Reset
    ``reset(seed=..., options=...)``: by default a start drawn uniformly over the first 80% of the
    route (``start`` fixes it), with optional random perturbations (``start_lateral``,
    ``start_heading``). ``options={"start": s}`` starts at s metres along the route,
    ``{"offset": (lateral, heading)}`` perturbs the start, ``{"pose": (x, y, yaw)}`` places the car anywhere.

    ## Options
    Every field of :class:`nerfgym.envs.config.CityConfig`, as keyword arguments of ``gym.make``:
    ``scene`` (a folder made by ``nerfgym bake``), ``renderer``, ``route`` ("loop", "outer",
    "zigzag" or a list of intersections), camera, car and reward parameters.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.config = CityConfig.from_kwargs(**options)
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"NerfCity: render_mode={render_mode!r}, expected None or 'rgb_array'")
        self.render_mode = render_mode
        self._fleet = Fleet(self.config, 1)
        self.action_space = self._fleet.action_space()
        self.observation_space = self._fleet.observation_space()
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.dt)}
        self._obs: Any = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._fleet.reset(0, self.np_random, options)
        self._obs = sub_env(self._fleet.observe(), 0)
        return self._obs, sub_env(self._fleet.info(), 0)

    def step(self, action):
        reward, terminated, info = self._fleet.step(np.asarray(action)[None], np.ones(1, bool))
        self._obs = sub_env(self._fleet.observe(), 0)
        return self._obs, float(reward[0]), bool(terminated[0]), False, {k: _scalar(v[0]) for k, v in info.items()}

    def render(self):
        return self._map_frame(0, self._obs) if self.render_mode == "rgb_array" else None


def _scalar(v: Any) -> Any:
    return v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v


class NerfCityVectorEnv(CityView, VectorEnv):
    """N NerfCity cars stepped and rendered in one call: ``gym.make_vec("NerfCity-v0", num_envs=N)``.

    Sub-env i behaves as ``NerfCityEnv`` reset with seed ``seed + i``. Autoreset follows Gymnasium
    1.x's default (next step): the step after an episode ends resets that sub-env and returns its
    first observation with reward 0. ``max_episode_steps`` truncates episodes (the registered 1000).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, render_mode: str | None = None, max_episode_steps: int | None = None,
                 **options: Any) -> None:
        if not (isinstance(num_envs, int) and num_envs > 0):
            raise ConfigError(f"NerfCity: num_envs={num_envs!r}, expected a positive int")
        self.config = CityConfig.from_kwargs(**options)
        self.num_envs, self.render_mode, self.max_episode_steps = num_envs, render_mode, max_episode_steps
        self._fleet = Fleet(self.config, num_envs)
        self.single_action_space = self._fleet.action_space()
        self.single_observation_space = self._fleet.observation_space()
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.dt)}
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._steps = np.zeros(num_envs, np.int64)
        self._autoreset = np.zeros(num_envs, bool)
        self._obs: Any = None

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else seed
        if seeds is not None:
            if len(seeds) != self.num_envs:
                raise ValueError(f"NerfCity reset: {len(seeds)} seeds for {self.num_envs} envs")
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i] = seeding.np_random(s)[0]
        opts = dict(options or {})
        mask = np.asarray(opts.pop("reset_mask", np.ones(self.num_envs, bool)), bool)
        for i in np.flatnonzero(mask).tolist():
            self._fleet.reset(i, self._rngs[i], opts)
        self._steps[mask] = 0
        self._autoreset[mask] = False
        self._obs = self._fleet.observe()
        return self._obs, self._info(self._fleet.info())

    def step(self, actions):
        active = ~self._autoreset
        reward, terminated, info = self._fleet.step(actions, active)
        for i in np.flatnonzero(self._autoreset):
            self._fleet.reset(int(i), self._rngs[i], None)
        self._steps = np.where(active, self._steps + 1, 0)
        truncated = (self._steps >= self.max_episode_steps) & ~terminated if self.max_episode_steps else np.zeros(
            self.num_envs, bool)
        self._autoreset = terminated | truncated
        self._obs = self._fleet.observe()
        if (~active).any():  # sub-envs that were just reset report their fresh state
            fresh = self._fleet.info()
            for k in info:
                if k in fresh:
                    info[k][~active] = fresh[k][~active]
                else:
                    info[k] = np.where(~active, False, info[k])
        return self._obs, reward.astype(np.float64), terminated, truncated, self._info(info)

    def _info(self, info: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for k, v in info.items():
            out[k], out[f"_{k}"] = v, np.ones(self.num_envs, bool)
        return out

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._map_frame(i, sub_env(self._obs, i)) for i in range(self.num_envs))
