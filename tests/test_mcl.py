"""The map-based localizer: its parts, and global localization of a real drive in the reference town."""

from dataclasses import replace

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


def test_no_true_pose_of_the_town_reaches_ours_self_training(monkeypatch):
    """Table I's Ours+self, run: what reaches its training is the field's sampled poses and the map-based
    localizer's labels of the unlabeled drives' frames (``self_labelled``: close to their true poses, never equal to
    them, the frames before the cloud converged left out); no true pose of a drive in the town, the test drive's
    included. The real training and labelling run; the test only records what they are given and return."""
    from nerfgym.agents import posenet
    from nerfgym.experiments import localization
    from nerfgym.experiments.protocol import Protocol

    trained, labelled = [], []
    train_pose, self_labelled = posenet.train_pose, localization.self_labelled

    def recorded_train(images, poses, *args, **kwargs):
        trained.append(np.array(poses))
        return train_pose(images, poses, *args, **kwargs)

    def recorded_labels(*args, **kwargs):
        labelled.append(self_labelled(*args, **kwargs))
        return labelled[-1]

    monkeypatch.setattr(posenet, "train_pose", recorded_train)
    monkeypatch.setattr(localization, "self_labelled", recorded_labels)
    protocol = replace(Protocol.tiny().localization, particles=1000, self_views=60)
    result = localization.localization_experiment(protocol, methods=(localization.SELF_ROW,))
    [(_, labels, truth)] = labelled
    assert len(labels) == 60 and result["table"][localization.SELF_ROW]["self_labels"] == 60
    error = np.linalg.norm(labels[:, :2] - truth[:, :2], axis=1)
    assert error.min() > 0 and np.median(error) < 0.1, np.median(error)
    [poses] = trained
    assert len(poses) == protocol.views + 60 and np.isin(labels, poses).all()  # the labels are trained on
    town = np.concatenate([truth, result["paths"]["truth"]])  # every true pose the experiment knows in the town
    nearest = np.abs(poses[:, None, :] - town[None]).max(-1).min(1)
    assert nearest.min() > 1e-6, nearest.min()


def test_a_prior_pose_starts_the_cloud_around_it():
    loc = MapLocalizer(NerfCityEnv(renderer="flat"), MCLConfig(particles=400))
    loc.reset(np.array([1.0, 2.0, 3.1]), np.array([0.1, 0.1, 0.05]))
    assert np.allclose(loc.particles[:, :2].mean(0), [1.0, 2.0], atol=0.02)
    assert np.abs(loc.particles[:, :2].std(0) - 0.1).max() < 0.02 and np.abs(loc.particles[:, 2]).max() <= np.pi
    with pytest.raises(ConfigError, match="a prior \\(3,\\) needs its std"):
        loc.reset(np.zeros(3))
