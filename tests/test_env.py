"""NerfCity-v0: API checks, determinism, the vector env, the car, the expert, bad input, SB3."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.envs.car import bicycle_step
from nerfgym.envs.city import NerfCityEnv
from nerfgym.envs.config import CityConfig
from nerfgym.envs.reward import reward
from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.town.routes import NAMED_ROUTES

OBS_MODES = [{}, {"depth": True}, {"state": True}, {"depth": True, "state": True, "control": "steer_speed"}]


@pytest.mark.parametrize("renderer", ["surface", "volumetric", "reference"])
@pytest.mark.parametrize("mode", OBS_MODES, ids=["rgb", "depth", "state", "all"])
def test_gymnasium_and_sb3_checkers_pass_without_warnings(renderer, mode):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("NerfCity-v0", renderer=renderer, render_mode="rgb_array", **mode).unwrapped)
        sb3_check_env(gym.make("NerfCity-v0", renderer=renderer, **mode).unwrapped)


def _rollout(env, steps, seed, action_seed=123):
    """Observations of ``steps`` random actions, resetting (without a seed) whenever an episode ends."""
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    frames = [obs]
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        if term or trunc:
            obs, _ = env.reset()
        frames.append(obs)
    return np.stack(frames)


def test_same_seed_same_actions_same_observations():
    a = _rollout(gym.make("NerfCity-v0"), 300, seed=7)
    b = _rollout(gym.make("NerfCity-v0"), 300, seed=7)
    assert np.array_equal(a, b)
    assert len({f.tobytes() for f in a[::15]}) > 15  # the car moved: frames differ
    c = _rollout(gym.make("NerfCity-v0"), 20, seed=8)
    assert not np.array_equal(a[:21], c)


def test_vector_env_matches_single_envs():
    n, steps = 3, 120
    venv = gym.make_vec("NerfCity-v0", num_envs=n, start_lateral=0.05, start_heading=0.2)
    singles = [gym.make("NerfCity-v0", start_lateral=0.05, start_heading=0.2) for _ in range(n)]
    rng = np.random.default_rng(0)
    vobs, _ = venv.reset(seed=10)
    sobs = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    done = [False] * n
    ends = 0
    for _ in range(steps):
        assert np.array_equal(vobs, np.stack(sobs))
        actions = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        vobs, vrew, vterm, vtrunc, _ = venv.step(actions)
        for i, e in enumerate(singles):
            if done[i]:  # Gymnasium's next-step autoreset: this step resets the sub-env
                sobs[i], _ = e.reset()
                done[i] = False
                assert vrew[i] == 0 and not vterm[i]
                continue
            sobs[i], r, term, trunc, _ = e.step(actions[i])
            assert r == pytest.approx(vrew[i]) and term == vterm[i] and trunc == vtrunc[i]
            done[i] = term or trunc
            ends += done[i]
    assert ends >= 2  # random steering ends episodes, so autoreset was exercised
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


def test_reward_with_no_env_around_it():
    config = CityConfig(speed=0.5, dt=0.1, lateral_weight=0.5, heading_weight=2.0, crash_penalty=10.0)
    r = reward(config, progress=np.array([0.05, 0.05, 0.0, 0.025]), lateral=np.array([0.0, 0.2, 0.0, 0.0]),
               heading_error=np.array([0.0, 0.0, 0.5, 0.0]), crash=np.array([False, False, False, True]),
               lane_width=0.4)
    # on the line at speed: +1 per step; half a lane off: -0.5 * 0.25; 0.5 rad off: -2 * 0.25; a crash: -10
    assert np.allclose(r, [1.0, 1.0 - 0.125, -0.5, 0.5 - 10.0])


def test_kinematics_match_highway_env():
    from highway_env.road.road import Road
    from highway_env.vehicle.kinematics import Vehicle

    class Car(Vehicle):
        LENGTH = 0.33  # highway-env's reference point sits mid-wheelbase: LENGTH plays the wheelbase

    from nerfgym.envs.scene import load_scene

    road = Road(load_scene().road)
    car = Car(road, [0.3, 0.2], heading=0.4, speed=0.5)
    x, y, yaw = np.array([0.3]), np.array([0.2]), np.array([0.4])
    rng = np.random.default_rng(1)
    for _ in range(50):
        steer = rng.uniform(-0.6, 0.6)
        car.act({"steering": steer, "acceleration": 0.0})
        car.step(0.1)
        x, y, yaw = bicycle_step(x, y, yaw, np.array([0.5]), np.array([steer]), 0.1, 0.33)
        assert np.allclose([x[0], y[0], yaw[0]], [*car.position, car.heading], atol=1e-9)


@pytest.mark.parametrize("route", sorted(NAMED_ROUTES))
def test_expert_drives_every_named_route_to_the_end(route):
    env = gym.make("NerfCity-v0", renderer="flat", route=route)
    obs, info = env.reset(seed=0, options={"start": 0.0})
    lateral = []
    for _ in range(1000):
        obs, _, term, trunc, info = env.step(info["expert_action"])
        lateral.append(info["lateral_error"])
        if term or trunc:
            break
    assert info["is_success"] and not info["off_road"] and not info["collision"]
    assert np.sqrt(np.mean(np.square(lateral))) < 0.05  # [m], a ninth of the lane; 0.02-0.03 measured


def test_leaving_the_road_terminates_with_a_penalty():
    env = gym.make("NerfCity-v0", renderer="flat")
    env.reset(seed=0, options={"start": 1.0})
    for _ in range(200):
        _, reward, term, _, info = env.step(np.array([1.0], np.float32))
        if term:
            break
    assert term and info["off_road"] and not info["is_success"] and reward < -5


def test_taking_another_street_ends_the_episode():
    env = gym.make("NerfCity-v0", renderer="flat", route="loop")
    lane = env.unwrapped.scene.road.get_lane(("2,0>2,1:o", "2,0>2,1:i", 0))  # a street the loop never takes
    x, y = lane.position(0.5, 0.0)
    env.reset(seed=0, options={"pose": (x, y, lane.heading_at(0.5))})
    _, reward, term, _, info = env.step(np.zeros(1, np.float32))
    assert term and info["off_route"] and not info["off_road"] and not info["is_success"] and reward < -5


def test_reset_options_place_the_car():
    env = gym.make("NerfCity-v0", renderer="flat")
    _, info = env.reset(seed=0, options={"start": 2.0, "offset": (0.1, 0.2)})
    assert info["distance"] == pytest.approx(2.0) and info["lateral_error"] == pytest.approx(0.1, abs=1e-9)
    assert info["heading_error"] == pytest.approx(0.2)
    _, info2 = env.reset(options={"pose": tuple(info["pose"])})
    assert np.allclose(info2["pose"], info["pose"]) and info2["lateral_error"] == pytest.approx(0.1, abs=0.01)


def test_bad_actions_and_options():
    env = gym.make("NerfCity-v0", renderer="flat")
    env.reset(seed=0)
    for bad in (np.array([np.nan], np.float32), np.array([np.inf], np.float32)):
        with pytest.raises(ValueError, match="NaN or infinity"):
            env.step(bad)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, np.float32))
    with pytest.raises(ConfigError, match="unknown option"):
        env.reset(options={"strat": 1.0})
    with pytest.raises(ConfigError, match="unknown option"):
        gym.make("NerfCity-v0", widht=32)
    with pytest.raises(ConfigError, match="route"):
        gym.make("NerfCity-v0", route="nowhere")


def test_out_of_range_actions_are_clipped():
    a, b = gym.make("NerfCity-v0", renderer="flat"), gym.make("NerfCity-v0", renderer="flat")
    a.reset(seed=3), b.reset(seed=3)
    for _ in range(5):
        oa, *_, ia = a.step(np.array([7.0], np.float32))
        ob, *_, ib = b.step(np.array([1.0], np.float32))
    assert np.array_equal(oa, ob) and np.allclose(ia["pose"], ib["pose"])


def test_missing_or_incompatible_scene_names_the_file(tmp_path):
    with pytest.raises(ArtifactError, match=str(tmp_path / "nope")):
        NerfCityEnv(scene=str(tmp_path / "nope"))
    from nerfgym.envs.scene import default_scene

    scene = tmp_path / "scene"
    scene.mkdir()
    (scene / "road_network.json").write_bytes((default_scene() / "road_network.json").read_bytes())
    with pytest.raises(ArtifactError, match="surface.npz: not found.*renderer='volumetric'.*nerfgym bake"):
        NerfCityEnv(scene=str(scene))
    (scene / "surface.npz").write_bytes(b"not a zip file")
    with pytest.raises(ArtifactError, match="surface.npz.*corrupt"):
        NerfCityEnv(scene=str(scene))
    (scene / "volumetric.npz").write_bytes(b"not a zip file")
    with pytest.raises(ArtifactError, match="volumetric.npz.*corrupt"):
        NerfCityEnv(scene=str(scene), renderer="volumetric")
    old = np.frombuffer(b'{"format": "nerfgym.baked_field", "format_version": 0}', np.uint8)
    np.savez(scene / "volumetric.npz", header=old, grid=np.zeros(1), empty=np.zeros(1), dense=np.zeros(1))
    with pytest.raises(ArtifactError, match="volumetric.npz.*version 0"):
        NerfCityEnv(scene=str(scene), renderer="volumetric")
    NerfCityEnv(scene=str(scene), renderer="flat")  # a road graph alone drives the flat renderer
    with pytest.raises(ArtifactError, match="scene.json"):
        NerfCityEnv(scene=str(scene), renderer="reference")


def test_render_map_and_record_video(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("NerfCity-v0", render_mode="rgb_array", renderer="flat"), str(tmp_path / "videos"),
                      episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (512, 512, 3) and frame.dtype == np.uint8
    for _ in range(30):
        *_, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


def _ppo_after(steps: int, seed: int, probe: np.ndarray) -> np.ndarray:
    """The mean action of PPO with the paper's network on ``probe`` observations after ``steps`` of learning."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from nerfgym.agents.sb3 import PaperCNN

    vec = make_vec_env("NerfCity-v0", n_envs=2, seed=seed, env_kwargs={"renderer": "flat"})
    model = PPO("CnnPolicy", vec, n_steps=64, batch_size=64, n_epochs=2, seed=seed, device="cpu",
                policy_kwargs={"features_extractor_class": PaperCNN})
    assert isinstance(model.policy.features_extractor, PaperCNN)
    model.learn(total_timesteps=steps)
    return model.predict(probe, deterministic=True)[0]


def test_sb3_ppo_learns_reproducibly():
    """PPO's policy moves on a fixed batch after a tiny budget, and a second run with the seed moves it alike
    (the env's seeding reaches SB3's vector env)."""
    env = gym.make("NerfCity-v0", renderer="flat")
    probe = np.stack([env.reset(seed=s)[0] for s in range(8)])
    before, after, again = _ppo_after(0, 0, probe), _ppo_after(256, 0, probe), _ppo_after(256, 0, probe)
    assert before.shape == (8, 1) and np.all(np.abs(after) <= 1)
    assert np.abs(after - before).max() > 1e-3 and np.array_equal(after, again)


@pytest.mark.slow
def test_sb3_ppo_runs_end_to_end_on_the_field():
    """PPO with the paper's network learns on the surface bake: 1024 steps move its weights, its value function
    then fits the last rollout's returns better than when that rollout was collected, and a second run with the
    seed ends with the same weights (another seed: other weights)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from nerfgym.agents.sb3 import PaperCNN

    def learn(seed: int):
        vec = make_vec_env("NerfCity-v0", n_envs=2, seed=seed)
        model = PPO("CnnPolicy", vec, n_steps=256, batch_size=128, n_epochs=2, seed=seed, device="cpu",
                    policy_kwargs={"features_extractor_class": PaperCNN})
        initial = torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().clone()
        model.learn(total_timesteps=1024)
        return model, initial, torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach()

    model, initial, weights = learn(0)
    assert model.num_timesteps >= 1024 and (weights - initial).abs().max() > 1e-3  # weights: BatchNorm's stats aside
    probe = np.stack([gym.make("NerfCity-v0").reset(seed=s)[0] for s in range(8)])
    action = model.predict(probe, deterministic=True)[0]
    assert action.shape == (8, 1) and np.all(np.abs(action) <= 1)
    buffer = model.rollout_buffer  # the last rollout, with its values as collected
    model.policy.set_training_mode(False)  # BatchNorm as at collection
    with torch.no_grad():
        values = model.policy.predict_values(torch.as_tensor(buffer.observations.reshape(-1, *buffer.obs_shape)))
    returns = buffer.returns.ravel()
    # 3 % lower after 2 epochs on it; with no value loss (vf_coef=0) or no step (learning_rate=0) 0.5 % higher
    assert np.mean((values.numpy().ravel() - returns) ** 2) < 0.99 * np.mean((buffer.values.ravel() - returns) ** 2)
    assert torch.equal(learn(0)[2], weights) and not torch.equal(learn(1)[2], weights)


def test_module_prefixed_id_for_subprocesses():
    env = gym.make("nerfgym:NerfCity-v0", renderer="flat")
    assert env.spec.max_episode_steps == 1000 and env.observation_space.shape == (64, 64, 3)
