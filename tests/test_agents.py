"""Agents: the pure-pursuit expert (analytic checks and full routes), perturbation labels."""

import gymnasium as gym
import numpy as np
import pytest

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.augment import AugmentConfig, augmentation_views, perturbed_poses, recovery_steering
from nerfgym.agents.expert import PurePursuitExpert
from nerfgym.envs.control import pure_pursuit
from nerfgym.errors import ConfigError
from nerfgym.town.routes import NAMED_ROUTES, Route


class _Line:
    """A straight route along +x, or a circle of radius r turning left, as a Route."""

    @staticmethod
    def straight() -> Route:
        s = np.linspace(0, 10, 1001)
        return Route("line", [], np.stack([s, 0 * s], -1), s, 0 * s)

    @staticmethod
    def circle(r: float) -> Route:
        phi = np.linspace(0, np.pi, 2001)
        xy = np.stack([r * np.sin(phi), r * (1 - np.cos(phi))], -1)
        return Route("circle", [], xy, r * phi, phi)


def test_pure_pursuit_on_a_straight_lane():
    route, lookahead, wheelbase = _Line.straight(), 0.4, 0.33
    # on the line, heading along it: no steering
    assert pure_pursuit(route, np.array([1.0]), np.array([[1.0, 0.0]]), np.array([0.0]), lookahead, wheelbase)[0] \
        == pytest.approx(0.0, abs=1e-9)
    # 0.1 m to the right of the line: the goal is 0.1 m left, 0.4 m ahead -> steer left by atan(2 L sin(a) / l_d)
    steer = pure_pursuit(route, np.array([1.0]), np.array([[1.0, -0.1]]), np.array([0.0]), lookahead, wheelbase)[0]
    ld = np.hypot(0.4, 0.1)
    assert steer == pytest.approx(np.arctan(2 * wheelbase * (0.1 / ld) / ld), rel=1e-9) and steer > 0


def test_pure_pursuit_on_a_curve_steers_the_curvature():
    r, wheelbase = 1.5, 0.33
    route = _Line.circle(r)
    s = np.array([1.0])
    xy, h = route.at(s)
    steer = pure_pursuit(route, s, xy, h, 0.3, wheelbase)[0]
    # on the circle the pursuit arc is the circle itself: steering = atan(L / r) (chord-interpolation error only)
    assert steer == pytest.approx(np.arctan(wheelbase / r), rel=0.01)


@pytest.mark.parametrize("renderer", ["surface", "reference"])
@pytest.mark.parametrize("route", sorted(NAMED_ROUTES))
def test_filtered_expert_drives_each_route_in_both_renderers(route, renderer):
    env = gym.make("NerfCity-v0", route=route, renderer=renderer)
    expert = PurePursuitExpert(env)
    obs, info = env.reset(seed=0, options={"start": 0.0})
    lateral, start = [], True
    for _ in range(1000):
        action, _ = expert.predict(obs, episode_start=np.array([start]))
        obs, _, term, trunc, info = env.step(action)
        lateral.append(info["lateral_error"])
        start = False
        if term or trunc:
            break
    assert info["is_success"] and not info["off_road"] and not info["collision"]
    assert np.sqrt(np.mean(np.square(lateral))) < 0.05


def test_the_driving_protocols_lookahead_reaches_the_expert():
    """DrivingProtocol.lookahead goes to every env of the experiment; a shorter one cuts the loop's corners less
    (the expert's course RMSE on the ideal car: 1.97 deg at 0.3 m, 2.49 at the default 0.4)."""
    from nerfgym.agents.deploy import deploy
    from nerfgym.errors import ConfigError
    from nerfgym.experiments.protocol import DrivingProtocol

    assert DrivingProtocol().env_options() == {}
    options = DrivingProtocol(lookahead=0.3).env_options()
    short, default = deploy(None, "loop", **options), deploy(None, "loop")
    assert short["interventions"] == default["interventions"] == 0
    assert short["course_rmse_deg"] < default["course_rmse_deg"] - 0.3
    with pytest.raises(ConfigError, match="lookahead"):
        DrivingProtocol(lookahead=0.0)


def test_drive_ahead_is_where_the_env_puts_the_car():
    """With latency the command given now lands a step later: drive_ahead, from the car's state and its pending
    command, is the pose the env's next step reaches (the ideal car otherwise), exactly."""
    from nerfgym.envs.control import drive_ahead

    env = gym.make("NerfCity-v0", route="loop", renderer="flat", latency=0.1)
    city, rng = env.unwrapped, np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(30):
        car = city.car_state()
        assert car.pending.shape == (1, 1, 1)
        xy, yaw, s = drive_ahead(city.config, city.route, car.x, car.y, car.yaw, car.steering, car.speed,
                                 car.distance, car.pending)
        env.step(rng.uniform(-0.5, 0.5, 1).astype(np.float32))  # whatever it is, it lands a step later
        now = city.car_state()
        np.testing.assert_allclose(xy[0], [now.x[0], now.y[0]], atol=1e-12)
        assert yaw[0] == pytest.approx(now.yaw[0], abs=1e-12) and s[0] == pytest.approx(now.distance[0], abs=1e-9)


def test_the_anticipating_expert_drives_the_real_car_within_two_degrees():
    """The expert's floor (issue 41): on the loop, on the protocol's real car (0.1 s latency, trim, jitter), the
    anticipating expert's course RMSE is at most 2.0 deg with no intervention, the old expert's 2.37 deg (it cuts
    the corners; at the new one's half lookahead without anticipating it weaves: 9 deg)."""
    from nerfgym.agents.deploy import deploy
    from nerfgym.agents.expert import ExpertConfig
    from nerfgym.envs.realcar import RealCar

    car = RealCar().options()
    new = deploy(None, "loop", seed=0, expert=ExpertConfig.anticipating(), **car)
    old = deploy(None, "loop", seed=0, **car)
    assert new["interventions"] == old["interventions"] == 0 and new["finished"]
    assert new["course_rmse_deg"] <= 2.0 < old["course_rmse_deg"]
    with pytest.raises(ConfigError, match="lookahead_ratio"):
        ExpertConfig(lookahead_ratio=0.0)


def test_expert_drives_a_vector_env():
    venv = gym.make_vec("NerfCity-v0", num_envs=3, renderer="flat")
    expert = PurePursuitExpert(venv)
    obs, _ = venv.reset(seed=0)
    action, _ = expert.predict(obs)
    assert action.shape == (3, 1)
    rewards = []
    for _ in range(50):
        obs, reward, term, trunc, _ = venv.step(expert.predict(obs)[0])
        rewards.append(reward)
    assert np.mean(rewards) > 0.8  # about +1 per step on the centre line


def test_recovery_labels_steer_back_toward_the_lane():
    env = gym.make("NerfCity-v0", renderer="flat", route="outer")
    route = env.unwrapped.route
    poses, s = perturbed_poses(env, AugmentConfig(views=400, wrong_side=0.0), seed=1)
    labels = recovery_steering(env, poses, s)
    _, lateral = route.project(poses[:, :2], np.searchsorted(route.s, s))
    heading = (poses[:, 2] - np.interp(s, route.s, route.heading) + np.pi) % (2 * np.pi) - np.pi
    ahead = np.interp(s + 0.6, route.s, route.heading)
    straight = np.abs(ahead - np.interp(s, route.s, route.heading)) < 1e-6  # no turn within reach
    # left of the line (lateral > 0) and facing along it: steer right (negative), and the reverse
    left = straight & (lateral > 0.05) & (np.abs(heading) < 0.05)
    right = straight & (lateral < -0.05) & (np.abs(heading) < 0.05)
    assert left.sum() > 5 and right.sum() > 5
    assert np.all(labels[left] < 0) and np.all(labels[right] > 0)
    # magnitude: a bigger offset asks for more steering
    far = np.abs(lateral) > 0.12
    near = np.abs(lateral) < 0.04
    sel = straight & (np.abs(heading) < 0.05)
    assert np.abs(labels[sel & far]).mean() > 2 * np.abs(labels[sel & near]).mean()


def test_augmentation_views_are_seeded_and_include_the_wrong_side():
    env = gym.make("NerfCity-v0", renderer="flat")
    a = augmentation_views(env, AugmentConfig(views=40), seed=3)
    b = augmentation_views(env, AugmentConfig(views=40), seed=3)
    assert a["images"].shape == (40, 64, 64, 3) and a["actions"].shape == (40, 1)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    _, lateral = env.unwrapped.route.project(a["poses"][:, :2])
    assert (lateral > 0.3).any()  # some views sit in the oncoming lane


@pytest.fixture(scope="module")
def views():
    env = gym.make("NerfCity-v0", renderer="flat")
    return augmentation_views(env, AugmentConfig(views=300), seed=0)


def test_bc_two_epochs_lower_the_loss_and_round_trip(views, tmp_path):
    from nerfgym.agents.bc import BCConfig, BCPolicy, train_bc

    policy, history = train_bc(views["images"], views["actions"], BCConfig(epochs=3, batch=32), progress=False)
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    action, _ = policy.predict(views["images"][0])
    assert action.shape == (1,) and -1 <= action[0] <= 1
    policy.save(tmp_path / "policy.pt")
    again = BCPolicy.load(tmp_path / "policy.pt")
    assert np.array_equal(again.predict(views["images"][:5])[0], policy.predict(views["images"][:5])[0])
    (tmp_path / "bad.pt").write_bytes(b"garbage")
    from nerfgym.errors import ArtifactError

    with pytest.raises(ArtifactError, match="bad.pt"):
        BCPolicy.load(tmp_path / "bad.pt")


def test_brightness_augmentation_steadies_the_policy_under_exposure_changes(views):
    from nerfgym.agents.bc import BCConfig, Photometric, train_bc
    from nerfgym.errors import ConfigError

    images = views["images"][:200].astype(np.float32)
    dark, light = (np.clip(images * g, 0, 255).astype(np.uint8) for g in (np.exp(-0.3), np.exp(0.3)))

    def shift(brightness: float) -> float:  # how far the steering moves between a dark and a light exposure
        config = BCConfig(epochs=5, photometric=Photometric(brightness))
        policy, _ = train_bc(views["images"], views["actions"], config, progress=False)
        return float(np.abs(policy.predict(dark)[0] - policy.predict(light)[0]).mean())

    plain, augmented = shift(0.0), shift(0.3)
    assert augmented < 0.7 * plain, (plain, augmented)
    with pytest.raises(ConfigError, match="brightness, contrast, colour, noise >= 0"):
        Photometric(brightness=-0.1)
    with pytest.raises(ConfigError, match="BCConfig.photometric: a Photometric expected"):
        BCConfig(photometric={"brightness": 0.2})


def test_photometric_augmentation_draws_each_part_only_when_on():
    import torch

    from nerfgym.agents.bc import Photometric, photometric

    images = torch.from_numpy(np.random.default_rng(0).integers(40, 200, (8, 16, 16, 3), dtype=np.uint8))
    base = images.float()
    for change in ({"brightness": 0.3}, {"contrast": 0.3}, {"colour": 0.3}, {"noise": 8.0}):
        a = photometric(images, Photometric(**change), np.random.default_rng(1))
        b = photometric(images, Photometric(**change), np.random.default_rng(1))
        assert torch.equal(a, b) and not torch.equal(a, base), change  # seeded, and it changes the images
        assert 0 <= float(a.min()) and float(a.max()) <= 255
    contrast = photometric(images, Photometric(contrast=0.3), np.random.default_rng(1))
    assert torch.allclose(contrast.mean((1, 2, 3)), base.mean((1, 2, 3)), atol=3.0)  # contrast keeps the mean
    assert not Photometric().on and Photometric(noise=1.0).on


def test_a_standardising_network_ignores_exposure_and_colour_balance():
    """With ``standardize`` what the trunk sees does not move when an image's exposure or a channel's gain does
    (below saturation); without it, it does. ``downsample`` shrinks it."""
    import torch

    from nerfgym.agents.models import DriveNet

    images = torch.from_numpy(np.random.default_rng(0).uniform(30, 120, (4, 64, 64, 3)).astype(np.float32))
    changed = images * torch.tensor([1.6, 1.2, 1.9])
    net = DriveNet(4, standardize=True, downsample=4)
    assert net.inputs(images).shape == (4, 3, 16, 16) and net(images).shape == (4, 4)
    standardized = net.inputs(images)  # zero mean and unit variance per image and channel, so of order 1
    assert float((net.inputs(changed) - standardized).abs().max()) < 0.03 * float(standardized.abs().max())
    plain = DriveNet(4)
    assert float((plain.inputs(changed) - plain.inputs(images)).abs().max()) > 0.1


def test_bc_policy_runs_in_sb3_evaluate_policy_and_drives(views):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from nerfgym.agents.bc import BCConfig, train_bc

    class HardLeft:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.ones(1, np.float32), None

    def mean_return(policy) -> float:
        env = Monitor(gym.make("NerfCity-v0", renderer="flat"))
        env.reset(seed=0)
        return float(evaluate_policy(policy, env, n_eval_episodes=2)[0])

    # 300 perturbation views, 5 epochs: enough to follow the road for a while; steering hard left leaves it at once
    policy, _ = train_bc(views["images"], views["actions"], BCConfig(epochs=5), progress=False)
    ours, left = mean_return(policy), mean_return(HardLeft())
    assert left < 0 and ours > 20 and ours > left + 40


def test_demo_collection_is_seeded_and_round_trips(tmp_path):
    from nerfgym.agents.demos import collect_demos, load_dataset, save_dataset

    env = gym.make("NerfCity-v0", renderer="flat")
    a = collect_demos(env, episodes=2, seed=4, noise=0.1, max_steps=60)
    b = collect_demos(env, episodes=2, seed=4, noise=0.1, max_steps=60)
    assert all(np.array_equal(a[k], b[k]) for k in a) and set(a["episodes"]) == {0, 1}
    c = collect_demos(env, episodes=2, seed=5, noise=0.1, max_steps=60)
    assert not np.array_equal(a["poses"][:60], c["poses"][:60])
    save_dataset(tmp_path / "demos.npz", a, {"episodes": 2, "seed": 4})
    data, header = load_dataset(tmp_path / "demos.npz")
    assert header["config"]["seed"] == 4 and all(np.array_equal(data[k], a[k]) for k in a)


def test_noiseless_demos_from_the_route_start_repeat_the_first():
    """Why Table II's DAgger rows replace the field's demos after the first: they are the first one again."""
    from nerfgym.agents.demos import collect_demos

    env = gym.make("NerfCity-v0", renderer="flat", start=0.0)
    d = collect_demos(env, episodes=2, seed=3, max_steps=60)
    first, second = (d["episodes"] == 0), (d["episodes"] == 1)
    assert first.sum() == second.sum() == 60
    assert np.array_equal(d["images"][first], d["images"][second])
    assert np.array_equal(d["actions"][first], d["actions"][second])


def test_a_dataset_from_another_route_or_camera_is_refused():
    from nerfgym.agents.demos import check_dataset_env
    from nerfgym.errors import ConfigError

    env = gym.make("NerfCity-v0", renderer="flat", route="loop")
    c = env.unwrapped.config
    images = np.zeros((2, c.height, c.width, 3), np.uint8)
    check_dataset_env({"images": images}, {"config": {"env": c.to_dict()}}, env, "ok.npz")
    with pytest.raises(ConfigError, match="other.npz: recorded on route 'outer'.*drives route 'loop'"):
        check_dataset_env({"images": images}, {"config": {"env": {"route": "outer"}}}, env, "other.npz")
    with pytest.raises(ConfigError, match=f"small.npz: .* 8x8 images, .* {c.width}x{c.height} images"):
        check_dataset_env({"images": images[:, :8, :8]}, {"config": {}}, env, "small.npz")


def test_bad_dataset_files_name_the_problem(tmp_path):
    from nerfgym.agents.demos import load_dataset, save_dataset
    from nerfgym.errors import ArtifactError

    images = np.zeros((4, 8, 8, 3), np.uint8)
    save_dataset(tmp_path / "short.npz", {"images": images, "actions": np.zeros((3, 1), np.float32)}, {})
    with pytest.raises(ArtifactError, match="'actions' has 3 rows"):
        load_dataset(tmp_path / "short.npz")
    save_dataset(tmp_path / "float.npz", {"images": images.astype(np.float32), "actions": np.zeros((4, 1))}, {})
    with pytest.raises(ArtifactError, match="uint8"):
        load_dataset(tmp_path / "float.npz")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ArtifactError, match="junk.npz.*corrupt"):
        load_dataset(tmp_path / "junk.npz")
    with pytest.raises(ArtifactError, match="not found"):
        load_dataset(tmp_path / "none.npz")


def test_bc_from_a_trained_policy_starts_where_it_left_off(views):
    """train_bc(init=...) fine-tunes a copy (DAgger's warm start): its first epoch's loss is well below a fresh
    network's, and the policy it started from is unchanged."""
    from nerfgym.agents.bc import BCConfig, train_bc

    images, actions, config = views["images"], views["actions"], BCConfig(epochs=3, batch=32)
    first, _ = train_bc(images, actions, config, progress=False)
    before = [t.clone() for t in first.net.state_dict().values()]
    _, fresh = train_bc(images, actions, config, progress=False)
    _, warm = train_bc(images, actions, config, progress=False, init=first)
    assert warm[0]["train_loss"] < 0.8 * fresh[0]["train_loss"]
    after = first.net.state_dict().values()
    assert all(np.array_equal(a.numpy(), b.numpy()) for a, b in zip(before, after, strict=True))


def test_dagger_aggregates_expert_labels(views):
    from nerfgym.agents.bc import BCConfig
    from nerfgym.agents.dagger import bc_trainer, dagger

    env = gym.make("NerfCity-v0", renderer="flat", start=0.0)
    calls = []
    policy, table = dagger(env, views["images"][:100], views["actions"][:100], bc_trainer(BCConfig(epochs=1)),
                           iterations=2, episodes=1, max_steps=40, evaluate=lambda p: calls.append(p) or {"ok": 1})
    assert [row["iteration"] for row in table] == [0, 1, 2] and len(calls) == 3
    assert table[1]["samples"] > 100 and table[2]["samples"] > table[1]["samples"]
    assert 0 < table[2]["policy_share"] <= 1 and table[2]["policy_share"] >= table[1]["policy_share"] - 0.3


def test_dagger_fine_tunes_an_sb3_policy_and_writes_each_iteration_as_minari(views, tmp_path, monkeypatch):
    """Any policy with SB3's predict: an SB3 actor-critic policy fine-tuned by behaviour cloning learns the
    labels (its error on the aggregate falls well below the untrained policy's), and each iteration's drives are
    a Minari dataset whose labels are the expert's, as load_dataset reads them."""
    pytest.importorskip("minari")
    from stable_baselines3 import PPO

    from nerfgym.agents.dagger import dagger, dagger_dataset_id
    from nerfgym.agents.demos import load_dataset
    from nerfgym.agents.sb3 import PaperCNN, sb3_trainer

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    env = gym.make("NerfCity-v0", renderer="flat", start=0.0)
    base = PPO("CnnPolicy", env, seed=0, device="cpu", policy_kwargs={"features_extractor_class": PaperCNN}).policy
    images, actions = views["images"][:200], views["actions"][:200]
    trained = []

    def train(x, y):
        trained.append((x, y))
        return sb3_trainer(base, epochs=8, seed=0)(x, y)

    policy, table = dagger(env, images, actions, train, iterations=2, episodes=1, max_steps=30,
                           minari_id="test/dagger-v0", config={"start": "300 perturbation views"})
    assert [row["samples"] for row in table] == [len(x) for x, _ in trained] and table[2]["samples"] > 200

    x, y = trained[-1]

    def error(p) -> float:
        return float(np.abs(p.predict(x, deterministic=True)[0] - y).mean())

    assert error(policy) < 0.6 * error(base)
    for it in (1, 2):
        data, header = load_dataset(dagger_dataset_id("test/dagger-v0", it))
        assert header["config"]["dagger"]["iteration"] == it and header["config"]["start"] == "300 perturbation views"
        n = table[it]["samples"] - 200
        np.testing.assert_array_equal(data["images"], trained[it][0][200:200 + n])
        np.testing.assert_array_equal(data["actions"], trained[it][1][200:200 + n])
    with pytest.raises(ConfigError, match="exists already"):
        dagger(env, images, actions, train, iterations=1, minari_id="test/dagger-v0")
