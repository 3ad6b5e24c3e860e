"""The real car's imperfections (``RealCar``, NerfCity-v0 options) and the human-like demos."""

import gymnasium as gym
import numpy as np
import pytest

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.demos import collect_demos
from nerfgym.agents.deploy import deploy
from nerfgym.envs.realcar import RealCar
from nerfgym.errors import ConfigError


def test_the_ideal_car_is_the_default_env():
    assert RealCar.ideal().options() == {k: 0.0 for k in RealCar().options()}
    a, b = (gym.make("NerfCity-v0", renderer="reference", start=0.0, **o) for o in ({}, RealCar.ideal().options()))
    obs_a, _ = a.reset(seed=3)
    obs_b, _ = b.reset(seed=3)
    for _ in range(5):
        obs_a, *_ = a.step(np.array([0.5], np.float32))
        obs_b, *_ = b.step(np.array([0.5], np.float32))
    assert np.array_equal(obs_a, obs_b)
    with pytest.raises(ConfigError, match="steer_noise"):
        gym.make("NerfCity-v0", steer_noise=-0.1)


def test_latency_bias_and_camera_effects():
    env = gym.make("NerfCity-v0", renderer="reference", start=0.0, latency=0.2, steer_bias=0.05).unwrapped
    env.reset(seed=0)
    steering = [env.step(np.array([1.0], np.float32))[4]["steering"] for _ in range(4)]
    # two steps of latency: the car first executes the pending "straight on", biased; then the command arrives
    assert steering[0] == pytest.approx(0.05) and steering[1] == pytest.approx(0.05)
    assert steering[2] > 0.3
    clean = gym.make("NerfCity-v0", renderer="reference", start=0.0)
    noisy = gym.make("NerfCity-v0", renderer="reference", start=0.0, camera_noise=2.0, exposure=0.1)
    a, _ = clean.reset(seed=1)
    b, _ = noisy.reset(seed=1)
    diff = b.astype(float) - a.astype(float)
    assert 0.5 < np.abs(diff).mean() < 40  # changed, not destroyed
    again, _ = gym.make("NerfCity-v0", renderer="reference", start=0.0, camera_noise=2.0, exposure=0.1).reset(seed=1)
    assert np.array_equal(again, b)  # the same seed, the same noise


def test_the_expert_still_drives_the_real_car_without_interventions():
    ideal = deploy(None, "loop", "reference", seed=0)
    real = deploy(None, "loop", "reference", seed=0, **RealCar().options())
    assert real["interventions"] == 0 and real["finished"]
    assert real["path"].shape != ideal["path"].shape or not np.allclose(real["path"], ideal["path"])


def test_human_like_demos_wander_and_are_labelled_by_the_expert():
    env = gym.make("NerfCity-v0", route="loop", renderer="reference", start=0.0)
    route = env.unwrapped.route

    def lateral(data):
        return route.project(data["poses"][:, :2])[1]

    straight = collect_demos(env, 1, seed=0)
    human = collect_demos(env, 1, seed=0, wander=0.05)
    assert np.sqrt(np.mean(lateral(human) ** 2)) > 1.25 * np.sqrt(np.mean(lateral(straight) ** 2))  # 0.042, 0.031
    assert np.abs(lateral(human)).max() < 0.5 * env.unwrapped.lane_width  # drifts, and stays in its lane
    # the labels steer back: the expert's own drive sits inside its curves (lateral offset and steering agree,
    # +0.97); the wandering driver's labels steer against its drift (-0.28)
    def agreement(data):
        return np.corrcoef(lateral(data), data["actions"][:, 0])[0, 1]

    assert agreement(human) < agreement(straight) - 0.5
