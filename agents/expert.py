"""The pure-pursuit expert as a policy: SB3's ``predict`` interface, privileged access to the car's pose."""

from __future__ import annotations

import numpy as np

from nerfgym.agents.pure_pursuit import expert_action, pure_pursuit


class PurePursuitExpert:
    """Pure pursuit on the env's route, with a first-order low-pass filter on the steering and constant speed.

    It reads the true pose of the env's car(s) (privileged), so it takes the env: a ``NerfCityEnv``
    (through any wrappers) or a ``NerfCityVectorEnv``. ``smoothing`` is the filter's time constant [s]
    (0: the raw pure-pursuit command, as ``info["expert_action"]`` reports it).
    """

    def __init__(self, env, lookahead: float | None = None, smoothing: float = 0.1) -> None:
        from gymnasium.vector import VectorEnv

        self.fleet = env.unwrapped.fleet
        self.batched = isinstance(env.unwrapped, VectorEnv)
        cfg = self.fleet.config
        self.lookahead = cfg.lookahead if lookahead is None else lookahead
        self.gain = cfg.dt / (smoothing + cfg.dt)
        self.steer = np.zeros(self.fleet.n)

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        """(actions, None) for the fleet's cars now; ``episode_start`` (N,) bool resets the filter."""
        f, cfg = self.fleet, self.fleet.config
        if episode_start is not None:
            self.steer[np.asarray(episode_start, bool).reshape(-1)] = 0.0
        raw = pure_pursuit(f.route, f.s, np.stack([f.x, f.y], -1), f.yaw, self.lookahead, cfg.wheelbase)
        self.steer += self.gain * (raw - self.steer)
        out = expert_action(cfg, self.steer)
        return (out if self.batched else out[0]), None


def expert_drive(env, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """One episode of ``env`` driven by the expert: the observations (T, ...) and the true poses (T, 3)."""
    expert = PurePursuitExpert(env)
    obs, info = env.reset(seed=seed)
    frames, poses, done, start = [obs], [info["pose"]], False, True
    while not done:
        obs, _, terminated, truncated, info = env.step(expert.predict(obs, episode_start=np.array([start]))[0])
        frames.append(obs)
        poses.append(info["pose"])
        done, start = terminated or truncated, False
    return np.stack(frames), np.stack(poses)
