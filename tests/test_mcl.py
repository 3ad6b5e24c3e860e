"""The map-based localizer: its parts, and global localization of a real drive in the reference town."""

import gymnasium as gym
import numpy as np
import pytest

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.expert import rollout
from nerfgym.agents.imu import ImuConfig, simulate_imu
from nerfgym.agents.mcl import MapLocalizer, MCLConfig, descriptors, localize_drive
from nerfgym.envs.city import NerfCityEnv
from nerfgym.errors import ConfigError


def test_descriptors_are_zero_mean_unit_vectors_that_tell_images_apart():
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (3, 64, 64, 3)).astype(np.uint8)
    for metric in ("gradient", "colour"):
        d = descriptors(images, 16, metric)
        assert np.allclose(d.mean(1), 0, atol=1e-5) and np.allclose(np.linalg.norm(d, axis=1), 1, atol=1e-4)
        assert d[0] @ d[0] == pytest.approx(1, abs=1e-4) and abs(d[0] @ d[1]) < 0.3
    with pytest.raises(ConfigError, match="metric"):
        MCLConfig(metric="sift")


def test_prediction_follows_the_odometry():
    loc = MapLocalizer(NerfCityEnv(renderer="flat"), MCLConfig(particles=50, motion_xy=0.0, motion_yaw=0.0))
    loc.particles = np.tile([1.0, 2.0, 0.0], (50, 1))
    loc.predict(rate=np.pi / 2 / 0.1, speed=0.0, dt=0.1)  # a quarter turn on the spot
    loc.predict(rate=0.0, speed=1.0, dt=0.1)  # then 0.1 m ahead, to +y (10% distance noise)
    assert np.allclose(loc.particles[:, 2], np.pi / 2) and np.allclose(loc.particles[:, 0], 1.0, atol=1e-9)
    assert np.abs(loc.particles[:, 1] - 2.1).max() < 0.05


def test_finds_the_car_in_the_reference_town_from_no_pose():
    city = NerfCityEnv()  # the default town's field: the map
    drive = rollout(gym.make("NerfCity-v0", route="outer", renderer="reference", start=0.0), seed=0, max_steps=80)
    frames, truth, dt = np.stack(drive.observations), drive.poses(), city.config.dt
    rate, speed = simulate_imu(truth, dt, ImuConfig(seed=0))
    est, converged = localize_drive(MapLocalizer(city), frames, rate, speed, dt)
    err = np.linalg.norm(est[:, :2] - truth[:, :2], axis=1)
    assert err[0] > 0.5  # it did not know where it was
    assert converged[-20:].all() and err[-20:].max() < 0.15, err[-20:]  # 0.02-0.06 m measured


def test_self_training_labels_are_the_localizers_never_the_truth():
    """Ours+self's labels (``self_labelled``): the map-based localizer's estimates from frames and IMU readings,
    close to the true poses and never equal to them; the frames before the cloud converged are not kept."""
    from nerfgym.experiments.localization import self_labelled
    from nerfgym.experiments.protocol import TINY_ROUTE

    city = NerfCityEnv()
    env = gym.make("NerfCity-v0", route=TINY_ROUTE.split(), renderer="reference", start=0.0)
    localizer = MapLocalizer(city, MCLConfig(particles=1000, seed=0))
    images, labels, truth = self_labelled(localizer, env, 60, wander=0.05, seed=0, imu=ImuConfig(seed=1))
    assert len(images) == len(labels) == len(truth) == 60
    error = np.linalg.norm(labels[:, :2] - truth[:, :2], axis=1)
    assert error.min() > 0 and np.median(error) < 0.1, np.median(error)


def test_a_prior_pose_starts_the_cloud_around_it():
    loc = MapLocalizer(NerfCityEnv(renderer="flat"), MCLConfig(particles=400))
    loc.reset(np.array([1.0, 2.0, 3.1]), np.array([0.1, 0.1, 0.05]))
    assert np.allclose(loc.particles[:, :2].mean(0), [1.0, 2.0], atol=0.02)
    assert np.abs(loc.particles[:, :2].std(0) - 0.1).max() < 0.02 and np.abs(loc.particles[:, 2]).max() <= np.pi
    with pytest.raises(ConfigError, match="a prior \\(3,\\) needs its std"):
        loc.reset(np.zeros(3))
