"""Localization (pose sampling, pose network, IMU, EKF), deployment with a safety driver, the SB3 vec env
and ``nerfgym collect``."""

import gymnasium as gym
import numpy as np
import pytest

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.ekf import EKFConfig, PoseEKF, track
from nerfgym.agents.imu import ImuConfig, dead_reckoning, simulate_imu
from nerfgym.agents.poses import drivable_poses, pose_rmse, route_poses
from nerfgym.envs.scene import load_scene
from nerfgym.town.routes import Route, wrap_angle


def test_drivable_poses_cover_the_roads_both_ways():
    scene = load_scene()
    poses = drivable_poses(scene.road, 2000, np.random.default_rng(0), heading_std=0.0)
    assert scene.on_road(poses[:, :2]).all()
    # both directions of every street: headings fall near all four axis directions
    nearest = np.round(poses[:, 2] / (np.pi / 2)) % 4
    assert {0, 1, 2, 3} <= set(nearest.astype(int).tolist())
    again = drivable_poses(scene.road, 2000, np.random.default_rng(0), heading_std=0.0)
    assert np.array_equal(poses, again)


def test_route_poses_lie_along_the_route_on_the_road():
    scene = load_scene()
    route = Route.build(scene.road, "outer")
    poses = route_poses(route, 500, np.random.default_rng(0), 0.45)
    assert scene.on_road(poses[:, :2]).all()
    nearest, lateral = route.project(poses[:, :2])
    s, heading = route.s[nearest], route.heading[nearest]
    assert np.abs(lateral).max() <= 0.45 * 0.9 / 2 + 0.01 and s.max() - s.min() > 0.9 * route.length
    assert np.abs(wrap_angle(poses[:, 2] - heading)).std() < 0.2  # the lane's heading, 0.15 rad of noise
    assert np.array_equal(poses, route_poses(route, 500, np.random.default_rng(0), 0.45))


def _route_poses(route: str = "outer", step: float = 0.05) -> tuple[np.ndarray, float]:
    r = Route.build(load_scene().road, route)
    s = np.arange(0.0, r.length, step)
    xy, h = r.at(s)
    return np.concatenate([xy, h[:, None]], 1), 0.1


def test_noise_free_imu_integrates_back_to_the_path():
    truth, dt = _route_poses()
    rate, speed = simulate_imu(truth, dt, ImuConfig(gyro_noise=0, gyro_bias=0, speed_noise=0, speed_scale=0))
    x, y, yaw = truth[0]
    for k in range(len(rate)):
        x, y = x + speed[k] * np.cos(yaw + rate[k] * dt / 2) * dt, y + speed[k] * np.sin(yaw + rate[k] * dt / 2) * dt
        yaw += rate[k] * dt
    assert np.hypot(x - truth[-1, 0], y - truth[-1, 1]) < 0.05 and abs(wrap_angle(yaw - truth[-1, 2])) < 1e-6


def test_odometry_of_a_noise_free_imu_retraces_the_car_through_its_turns():
    """The car's poses are at mid-wheelbase, which slips sideways in a turn: the odometry integrates the car's own
    kinematic model (the slip angle from the yaw rate and the speed) and retraces a real drive; along the yaw alone
    it drifts off in the turns."""
    from nerfgym.agents.expert import rollout

    env = gym.make("NerfCity-v0", route="outer", renderer="flat", start=0.0)
    truth, config = rollout(env, seed=0).poses(), env.unwrapped.config
    rate, speed = simulate_imu(truth, config.dt, ImuConfig(gyro_noise=0, gyro_bias=0, speed_noise=0, speed_scale=0))

    def error(wheelbase):
        return np.linalg.norm(dead_reckoning(truth[0], rate, speed, config.dt, wheelbase)[:, :2] - truth[:, :2], axis=1)

    assert error(config.wheelbase).max() < 1e-3 and error(None).max() > 0.1


def test_ekf_motion_jacobians_match_finite_differences():
    ekf = PoseEKF(np.array([0.1, 0.1, 0.05]), ImuConfig(wheelbase=0.33))
    x, dt, h = np.array([1.0, 2.0, 0.3, 0.02, 1.03]), 0.1, 1e-6

    def slope(rate, speed, dx=0.0, dr=0.0, dv=0.0):  # d state' / d (one input), central differences
        ahead = ekf.motion(x + dx, rate + dr, speed + dv, dt)[0]
        return (ahead - ekf.motion(x - dx, rate - dr, speed - dv, dt)[0]) / (2 * h)

    for rate, speed in ((0.8, 0.5), (0.0, 0.5), (-1.2, 0.4), (0.5, -0.3)):
        _, F, G = ekf.motion(x, rate, speed, dt)
        by_state = np.stack([slope(rate, speed, dx=h * e) for e in np.eye(5)], 1)
        by_readings = np.stack([slope(rate, speed, dv=h), slope(rate, speed, dr=h)], 1)
        assert np.allclose(F, by_state, atol=1e-7) and np.allclose(G, by_readings, atol=1e-7), (rate, speed)


def test_ekf_beats_noisy_estimates_and_finds_the_gyro_bias():
    truth, dt = _route_poses()
    rng = np.random.default_rng(0)
    std = np.array([0.15, 0.15, 0.1])
    measured = truth + rng.normal(0, 1, truth.shape) * std
    measured[::25, :2] += 3.0  # outliers the gate must reject; the first estimate is one (the filter restarts)
    imu = ImuConfig(gyro_bias=0.1, speed_scale=0.05, seed=3)
    rate, speed = simulate_imu(truth, dt, imu)
    true_bias = np.mean(rate - wrap_angle(np.diff(truth[:, 2])) / dt)
    true_scale = np.mean(speed) / np.mean(np.linalg.norm(np.diff(truth[:, :2], axis=0), axis=1) / dt)
    fused, stats = track(PoseEKF(std, imu), measured, rate, speed, dt)
    alone, filtered = pose_rmse(measured[10:], truth[10:]), pose_rmse(fused[10:], truth[10:])
    assert filtered["position_rmse_m"] < 0.2 * alone["position_rmse_m"]
    assert filtered["yaw_rmse_deg"] < 0.5 * alone["yaw_rmse_deg"]
    assert stats["restarts"] == 1 and stats["rejected"] >= len(truth) // 25 - 1
    assert abs(stats["gyro_bias_estimate"] - true_bias) < 0.2 * abs(true_bias)
    assert abs(stats["speed_scale_estimate"] - 1 / true_scale) < 0.02


def test_pose_network_loss_falls_and_round_trips(tmp_path):
    from nerfgym.agents.bc import BCConfig
    from nerfgym.agents.posenet import PoseNet, train_pose
    from nerfgym.errors import ArtifactError

    city = gym.make("NerfCity-v0", renderer="flat").unwrapped
    poses = drivable_poses(city.scene.road, 256, np.random.default_rng(0))
    images = city.views(poses)
    net, history = train_pose(images, poses, city.scene.bounds,
                              BCConfig(epochs=4, batch=32, lr_final=1e-4, filters=16), progress=False)
    assert net.net.trunk[0].out_channels == 16  # a larger encoder than the paper's 8 filters
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    assert history[-1]["lr"] == pytest.approx(1e-4, rel=1e-6) and history[0]["lr"] < 1e-2  # cosine decay
    est = net.predict(images[:8])
    assert est.shape == (8, 3) and np.isfinite(est).all()
    net.save(tmp_path / "pose.pt")
    assert np.allclose(PoseNet.load(tmp_path / "pose.pt").predict(images[:8]), est)
    from nerfgym.agents.bc import BCPolicy

    with pytest.raises(ArtifactError, match="pose.pt.*nerfgym.bc_policy"):
        BCPolicy.load(tmp_path / "pose.pt")


def test_safety_driver_counts_interventions():
    import gymnasium as gym

    from nerfgym.agents.deploy import course_errors, deploy, yaw_breakdown

    expert = deploy(None, "loop", renderer="flat")
    assert expert["finished"] and expert["interventions"] == 0 and expert["position_rmse_m"] < 0.05
    # on the line, the car travels along the tangent while its body is off by the slip angle in curves
    assert expert["course_rmse_deg"] < 3.0 < expert["body_yaw_rmse_deg"]  # 2.56 and 5.13 deg measured
    # the yaw split of the driven path is Table II's figure; never out of its lane
    route = gym.make("NerfCity-v0", route="loop", renderer="flat").unwrapped.route
    split = yaw_breakdown(expert["path"], route)
    assert split["all"] == expert["course_rmse_deg"]
    assert split["out"] == 0 and split["in lane"] == split["all"]

    class Left:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.array([1.0], np.float32), None

    left = deploy(Left(), "loop", renderer="flat")
    assert left["interventions"] >= 10 and left["position_rmse_m"] > expert["position_rmse_m"]
    assert yaw_breakdown(left["path"], route)["out"] > 0.2  # it leaves its lane before every intervention
    # the steps left out of the course error are the safety driver's resets, one per intervention
    assert len(course_errors(left["path"], route)[0]) == left["steps"] - left["interventions"]


def test_sb3_vec_env_resets_in_the_same_step():
    from nerfgym.agents.sb3 import NerfCityVecEnv

    vec = NerfCityVecEnv(3, seed=0, renderer="flat")
    obs = vec.reset()
    assert obs.shape == (3, 64, 64, 3)
    done_seen = False
    for _ in range(200):
        obs, reward, done, infos = vec.step(np.ones((3, 1), np.float32))  # hard left: episodes end soon
        assert reward.shape == (3,) and obs.shape == (3, 64, 64, 3)
        for i in np.flatnonzero(done):
            done_seen = True
            assert infos[i]["terminal_observation"].shape == (64, 64, 3) and infos[i]["episode"]["l"] > 0
            assert not np.array_equal(infos[i]["terminal_observation"], obs[i])  # obs[i]: the new episode's first
    assert done_seen


def test_collect_cli_writes_demos_and_perturbations(tmp_path):
    from nerfgym.agents.demos import load_dataset
    from nerfgym.cli import main

    out = tmp_path / "demos.npz"
    assert main(["collect", "--out", str(out), "--renderer", "flat", "--episodes", "1", "--perturbations", "32",
                 "--quiet"]) == 0
    data, header = load_dataset(out)
    assert (data["episodes"] == -1).sum() == 32 and (data["episodes"] == 0).sum() > 50
    assert header["config"]["augment"]["views"] == 32 and header["config"]["env"]["renderer"] == "flat"
    assert main(["collect", "--out", str(out), "--renderer", "flat", "--route", "nowhere"]) == 2


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_ekf_given_a_network_that_outputs_noise_is_never_worse_than_odometry(seed):
    truth, dt = _route_poses()
    rng = np.random.default_rng(seed)
    imu = ImuConfig(seed=seed)
    rate, speed = simulate_imu(truth, dt, imu)
    noise = drivable_poses(load_scene().road, len(truth), rng)  # somewhere on the roads, every frame anew
    fused, stats = track(PoseEKF(np.array([0.3, 0.3, 0.1]), imu), noise, rate, speed, dt, start=truth[0])
    alone = pose_rmse(dead_reckoning(truth[0], rate, speed, dt), truth)
    assert stats["restarts"] == 0 and stats["used"] == 0  # a few pass the gate by chance; none is trusted
    assert pose_rmse(fused, truth)["position_rmse_m"] <= alone["position_rmse_m"] + 1e-9
    assert pose_rmse(fused, truth)["yaw_rmse_deg"] <= alone["yaw_rmse_deg"] + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_ekf_from_a_known_start_does_not_cost_a_good_network_its_accuracy(seed):
    truth, dt = _route_poses()
    rng = np.random.default_rng(seed)
    imu = ImuConfig(seed=seed)
    rate, speed = simulate_imu(truth, dt, imu)
    error = np.zeros_like(truth)  # a network 0.07 m and 0.8 deg off, its errors slow to change as a place's are
    for k in range(1, len(truth)):
        error[k] = 0.9 * error[k - 1] + np.sqrt(1 - 0.9**2) * rng.normal(0, 1, 3) * [0.07, 0.07, np.radians(0.8)]
    measured = truth + error
    fused, stats = track(PoseEKF(np.array([0.05, 0.05, 0.01]), imu), measured, rate, speed, dt, start=truth[0])
    alone, filtered = pose_rmse(measured, truth), pose_rmse(fused, truth)
    assert stats["used"] > 0.9 * len(truth)
    assert filtered["position_rmse_m"] <= alone["position_rmse_m"]
    assert filtered["yaw_rmse_deg"] <= 1.02 * alone["yaw_rmse_deg"]  # slow errors: no filter averages them away


def test_ekf_does_not_use_a_network_that_learnt_only_the_middle_of_the_town():
    truth, dt = _route_poses()
    imu = ImuConfig(seed=2)
    rate, speed = simulate_imu(truth, dt, imu)
    middle = np.tile([4.0, 4.0, 0.0], (len(truth), 1))  # honest about it: 3 m off on held-out views
    fused, stats = track(PoseEKF(np.array([3.0, 3.0, 1.5]), imu), middle, rate, speed, dt, start=truth[0])
    assert stats["used"] == 0
    assert np.allclose(fused, dead_reckoning(truth[0], rate, speed, dt))


def test_ekf_measures_its_noise_on_the_drive_and_does_not_restart_onto_a_burst_of_outliers():
    truth, dt = _route_poses()
    rng = np.random.default_rng(5)
    imu = ImuConfig(seed=5)
    rate, speed = simulate_imu(truth, dt, imu)
    claimed = np.array([0.05, 0.05, 0.03])  # what the network's held-out views showed; the truth is 3x worse
    measured = truth + rng.normal(0, 1, truth.shape) * 3 * claimed
    measured[200:230] = drivable_poses(load_scene().road, 30, rng)  # 3 s of nonsense: more than 5 in a row
    fused, stats = track(PoseEKF(claimed, imu), measured, rate, speed, dt, start=truth[0])
    assert stats["restarts"] == 0 and stats["rejected"] >= 28
    assert np.all(np.asarray(stats["meas_std"])[:2] > 2 * claimed[:2])  # measured over its first 10 s
    alone = pose_rmse(dead_reckoning(truth[0], rate, speed, dt), truth)["position_rmse_m"]
    assert pose_rmse(fused, truth)["position_rmse_m"] < 0.5 * alone


def test_ekf_from_a_known_start_rides_out_wrong_estimates():
    truth, dt = _route_poses()
    imu = ImuConfig(gyro_noise=0.01, gyro_bias=0.005, speed_scale=0.01, seed=1)  # a good IMU: drifts slowly
    rate, speed = simulate_imu(truth, dt, imu)
    wrong = truth + np.array([2.5, -2.0, 1.0])  # a network that always picks the wrong street
    ekf = PoseEKF(np.array([0.1, 0.1, 0.05]), imu, EKFConfig(reinit_after=None))
    fused, stats = track(ekf, wrong, rate, speed, dt, start=truth[0])
    assert stats["used"] == 0 and pose_rmse(fused, truth)["position_rmse_m"] < 0.3


def test_ekf_alone_finds_a_gyro_bias_on_a_straight_drive_and_gates_a_wild_estimate():
    dt, n = 0.1, 400
    rng = np.random.default_rng(0)
    truth = np.stack([0.5 * dt * np.arange(n), np.zeros(n), np.zeros(n)], 1)  # 40 s due east at 0.5 m/s
    rate = 0.04 + rng.normal(0.0, 0.01, n - 1)  # a gyro biased by 0.04 rad/s: 1.6 rad of drift alone
    speed = 0.5 + rng.normal(0.0, 0.01, n - 1)
    std = np.array([0.05, 0.05, 0.02])
    measured = truth + rng.normal(0.0, 1.0, truth.shape) * std
    imu = ImuConfig(gyro_noise=0.01, gyro_bias=0.05, speed_noise=0.01, speed_scale=0.01)
    ekf = PoseEKF(std, imu, EKFConfig(calibrate=0))  # the estimates' noise is known: no calibration
    fused, stats = track(ekf, measured, rate, speed, dt, start=truth[0])
    assert abs(stats["gyro_bias_estimate"] - 0.04) < 0.002 and abs(stats["speed_scale_estimate"] - 1.0) < 0.01
    assert stats["used"] > 0.95 * n and stats["rejected"] == 0
    assert np.abs(fused[:, 1]).max() < 0.05 and np.abs(fused[:, 2]).max() < 0.05  # [m], [rad]
    ekf.predict(rate[0], speed[0], dt)
    predicted = ekf.pose
    ekf.update(predicted + np.array([5.0, 3.0, 2.0]))  # metres and radians off: the gate rejects it
    assert ekf.counts["rejected"] == 1 and np.array_equal(ekf.pose, predicted)


def test_ekf_config_names_the_bad_field():
    from nerfgym.errors import ConfigError

    with pytest.raises(ConfigError, match="window >= 1"):
        EKFConfig(window=0)
    with pytest.raises(ConfigError, match="trust in"):
        EKFConfig(trust=1.5)
