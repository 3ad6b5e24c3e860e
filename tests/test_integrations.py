"""What users plug in: Gymnasium's observation wrappers, SB3's subprocess and frame-stacking vector envs, and
RLlib's env creator, and docs/integrations.md's rl-zoo3 command (Minari and RLlib's training have their own tests)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import nerfgym  # noqa: F401  (registers NerfCity-v0)

ROOT = Path(__file__).resolve().parents[1]


def test_gymnasium_observation_wrappers():
    from gymnasium.wrappers import FrameStackObservation, GrayscaleObservation, ResizeObservation

    env = FrameStackObservation(ResizeObservation(GrayscaleObservation(gym.make("NerfCity-v0", renderer="flat")),
                                                  (32, 48)), stack_size=4)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape == (4, 32, 48) and obs.dtype == np.uint8
    assert obs.any() and all(np.array_equal(obs[i], obs[3]) for i in range(3))  # padded with the reset's frame
    for _ in range(3):
        obs, *_ = env.step(np.zeros(1, np.float32))
    assert env.observation_space.contains(obs)
    assert not np.array_equal(obs[0], obs[3])  # the car moved


def value_errors(model) -> tuple[float, float]:
    """Mean squared error of an SB3 PPO's value function against its last rollout's returns: as collected (before
    the update that rollout fed) and now."""
    import torch

    buffer = model.rollout_buffer
    observations = torch.as_tensor(buffer.observations.reshape(-1, *buffer.obs_shape))
    with torch.no_grad():
        now = model.policy.predict_values(observations).numpy().ravel()
    returns = buffer.returns.ravel()
    return float(np.mean((buffer.values.ravel() - returns) ** 2)), float(np.mean((now - returns) ** 2))


@pytest.mark.slow  # 15 s, subprocesses: CI runs it after the default run (.ci/run)
def test_sb3_subproc_vec_env_with_frame_stack():
    """PPO learns through SB3's subprocess and frame-stacking vector envs: after one update its policy has moved on
    fixed stacked views and its value function fits the rollout's returns better."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecFrameStack

    vec = VecFrameStack(SubprocVecEnv([lambda: gym.make("nerfgym:NerfCity-v0", renderer="flat")] * 2), n_stack=3)
    try:
        probe = vec.reset().copy()  # a copy: the frame stack writes into the array it returned
        assert probe.shape == (2, 64, 64, 9)  # channels last, 3 frames
        model = PPO("CnnPolicy", vec, n_steps=32, batch_size=32, n_epochs=1, seed=0)
        before = model.predict(probe, deterministic=True)[0]
        model.learn(64)
        assert model.num_timesteps == 64
        assert np.abs(model.predict(probe, deterministic=True)[0] - before).max() > 1e-3
        collected, now = value_errors(model)
        assert now < 0.9 * collected
    finally:
        vec.close()


def test_make_env_scales_images_for_rllib():
    from nerfgym.agents.rllib import make_env

    vec = make_env({"renderer": "flat", "num_envs": 3})
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (3, 64, 64, 3) and obs.dtype == np.float32 and 0 < obs.max() <= 1
    assert vec.single_observation_space.contains(obs[0]) and vec.observation_space.contains(obs)
    single = make_env({"renderer": "flat"})
    assert single.observation_space.contains(single.reset(seed=0)[0])


@pytest.mark.slow
def test_rl_zoo3_readme_command(tmp_path):
    pytest.importorskip("rl_zoo3")
    # docs/integrations.md's command, for 512 steps of 2 envs
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "NerfCity-v0", "--gym-packages", "nerfgym",
           "--conf-file", str(ROOT / "examples/hyperparams/ppo.py"), "--seed", "0", "-n", "512", "--eval-freq", "-1",
           "--hyperparams", "n_envs:2", "n_steps:128", "batch_size:64", "--log-folder", str(tmp_path)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert re.search(r"total_timesteps\s*\|\s*512\b", done.stdout), done.stdout[-2000:]
    assert (tmp_path / "ppo/NerfCity-v0_1/NerfCity-v0.zip").exists()
