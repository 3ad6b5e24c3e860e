"""The pure-pursuit expert as a policy (SB3's ``predict``, privileged access to the car's pose), and the
one loop that drives an episode with it labelling every step."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nerfgym.envs.control import drive_ahead, encode_action, lookahead_at, pure_pursuit
from nerfgym.errors import ConfigError


@dataclass(frozen=True)
class ExpertConfig:
    """How the expert drives: the options of :class:`PurePursuitExpert`, with the lookahead as a multiple of the
    env's (``CityConfig.lookahead``, its car's), so that one config fits every car and scale.

    The default is the expert of the reports before 2026-12-24: pure pursuit from where the car is, filtered.
    ``ExpertConfig.anticipating()`` steers for where the car will be when its command lands, which lets it look half
    as far ahead without weaving under the real car's latency: it cuts corners less.
    """

    lookahead_ratio: float = 1.0
    """The pure-pursuit lookahead over the env's."""
    smoothing: float = 0.1
    """The steering filter's time constant [s]; 0: none."""
    anticipate: bool = False
    """Steer from the pose the car will have when the command lands (the env's ``latency``), not from where it is."""

    def __post_init__(self) -> None:
        if not (self.lookahead_ratio > 0 and self.smoothing >= 0):
            raise ConfigError(f"ExpertConfig: lookahead_ratio > 0 and smoothing >= 0 expected, got {self}")

    @classmethod
    def anticipating(cls) -> ExpertConfig:
        """The expert that steers for where the car will be, at half the env's lookahead."""
        return cls(lookahead_ratio=0.5, anticipate=True)

    def make(self, env) -> PurePursuitExpert:
        """This expert on ``env``."""
        return PurePursuitExpert(env, self.lookahead_ratio * env.unwrapped.config.lookahead, self.smoothing,
                                 self.anticipate)


EXPERTS = {"old": ExpertConfig(), "anticipating": ExpertConfig.anticipating()}
"""The experts by name, as command lines choose them (``nerfgym reproduce --expert``, the examples)."""


class PurePursuitExpert:
    """Pure pursuit on the env's route, with a first-order low-pass filter on the steering; the speed the env's
    cruise control (IDM, with traffic) sets, or ``speed``.

    It reads the true pose of the env's car(s) (privileged), so it takes the env: a ``NerfCityEnv``
    (through any wrappers) or a ``NerfCityVectorEnv``. ``smoothing`` is the filter's time constant [s]
    (0: the raw pure-pursuit command, as ``info["expert_action"]`` reports it). ``lateral`` [m] (a float or
    (N,)) shifts the line it follows to the left of the route's centre line (a human driver's wander).

    ``anticipate``: steer for where the car will be when the command lands, the commands still pending (the real
    car's ``latency``) driven first (:func:`~nerfgym.envs.control.drive_ahead`); False: from where it is now.
    :class:`ExpertConfig` names these options.
    """

    lateral: float | np.ndarray = 0.0

    def __init__(self, env, lookahead: float | None = None, smoothing: float = 0.1, anticipate: bool = False) -> None:
        from gymnasium.vector import VectorEnv

        self.env = env.unwrapped
        self.batched = isinstance(self.env, VectorEnv)
        cfg = self.env.config
        self.lookahead = cfg.lookahead if lookahead is None else lookahead
        self.anticipate = anticipate
        self.gain = cfg.dt / (smoothing + cfg.dt)
        self.steer = np.zeros(self.env.num_envs if self.batched else 1)

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        """(actions, None) for the env's cars now; ``episode_start`` (N,) bool resets the filter."""
        cfg, car = self.env.config, self.env.car_state()
        if episode_start is not None:
            self.steer[np.asarray(episode_start, bool).reshape(-1)] = 0.0
        route, xy, yaw, s = self.env.route, np.stack([car.x, car.y], -1), car.yaw, car.distance
        if self.anticipate:
            xy, yaw, s = drive_ahead(cfg, route, car.x, car.y, yaw, car.steering, car.speed, s, car.pending)
        if np.any(self.lateral):  # follow the line `lateral` to the left: move the car as far to the right
            _, h = route.at(s)
            xy = xy - np.asarray(self.lateral)[..., None] * np.stack([-np.sin(h), np.cos(h)], -1)
        lookahead = lookahead_at(cfg, self.lookahead, car.cruise)
        raw = pure_pursuit(route, s, xy, yaw, lookahead, cfg.wheelbase)
        self.steer += self.gain * (raw - self.steer)
        out = encode_action(cfg, self.steer, car.cruise)
        return (out if self.batched else out[0]), None


# act(observation, expert label, episode start) -> the action the env executes
Act = Callable[[Any, np.ndarray, bool], np.ndarray]


@dataclass
class Rollout:
    """One drive: ``observations`` and ``infos`` (T + 1: after the reset, then after each step), the expert's
    ``labels``, the executed ``actions`` and the ``rewards`` (T each), and how it ended."""

    observations: list = field(default_factory=list)
    infos: list[dict] = field(default_factory=list)
    labels: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False
    stopped: bool = False

    def poses(self) -> np.ndarray:
        """(T + 1, 3) [x, y, yaw] of the car after the reset and after each step."""
        return np.stack([i["pose"] for i in self.infos])


def rollout(env, act: Act | None = None, *, seed: int | None = None, options: dict | None = None,
            max_steps: int = 1000, until: Callable[[dict], bool] | None = None,
            expert: ExpertConfig = ExpertConfig()) -> Rollout:
    """Drive one episode of ``env`` (a single NerfCity env), the pure-pursuit expert (``expert``) labelling every
    step.

    ``act`` chooses the executed action from (observation, expert label, episode start); by default the
    expert drives. The drive ends when the episode does, after ``max_steps``, or when ``until(info)``
    holds after a step (``stopped``).
    """
    labeller = expert.make(env)
    obs, info = env.reset(seed=seed, options=options)
    out = Rollout([obs], [info])
    for k in range(max_steps):
        label, _ = labeller.predict(obs, episode_start=np.array([k == 0]))
        action = label if act is None else act(obs, label, k == 0)
        obs, reward, out.terminated, out.truncated, info = env.step(action)
        out.observations.append(obs)
        out.infos.append(info)
        out.labels.append(label)
        out.actions.append(action)
        out.rewards.append(float(reward))
        if out.terminated or out.truncated:
            break
        if until is not None and until(info):
            out.stopped = True
            break
    return out
