"""Traffic (``traffic=N``): highway-env's IDM, the right of way, parked cars, collisions, the cars in every
renderer's pictures and on the map, respawning, determinism, the vector env, the checkers and bad options."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.deploy import deploy
from nerfgym.agents.expert import PurePursuitExpert
from nerfgym.cameras import Camera, look_at, project
from nerfgym.envs.car import car_boxes
from nerfgym.envs.config import RENDERERS
from nerfgym.envs.flow import IDM, idm_acceleration
from nerfgym.envs.lanes import rectangles_overlap
from nerfgym.envs.traffic import SPAWN_DISTANCE
from nerfgym.envs.viz import MapView
from nerfgym.errors import ConfigError
from nerfgym.render.boxes import draw_boxes
from nerfgym.town.roads import save_road_network

LENGTH, WIDTH = 0.45, 0.2  # the env's default car


def test_idm_is_highway_envs_scaled_to_the_car():
    q, raw = IDM.scaled(LENGTH), IDM.scaled(IDMVehicle.LENGTH)  # a 5 m car gets highway-env's own constants
    assert (raw.a, raw.b, raw.acc_max, raw.d0, raw.time_gap, raw.delta) == (
        IDMVehicle.COMFORT_ACC_MAX, -IDMVehicle.COMFORT_ACC_MIN, IDMVehicle.ACC_MAX, IDMVehicle.DISTANCE_WANTED,
        IDMVehicle.TIME_WANTED, IDMVehicle.DELTA)
    k = LENGTH / IDMVehicle.LENGTH  # distances and accelerations by the car's size, times unchanged
    assert (q.a, q.b, q.acc_max, q.d0) == pytest.approx((raw.a * k, raw.b * k, raw.acc_max * k, raw.d0 * k))
    assert (q.time_gap, q.delta) == (raw.time_gap, raw.delta)

    class Scaled(IDMVehicle):  # highway-env's IDM with the constants the env uses
        COMFORT_ACC_MAX, COMFORT_ACC_MIN, ACC_MAX = q.a, -q.b, q.acc_max
        DISTANCE_WANTED, TIME_WANTED, DELTA = q.d0, q.time_gap, q.delta

    net = RoadNetwork()
    net.add_lane("a", "b", StraightLane([0.0, 0.0], [100.0, 0.0]))
    road = Road(net, [])
    rng = np.random.default_rng(0)
    for _ in range(200):
        v, v0, d, lead = rng.uniform(0, 1), rng.uniform(0.1, 1), rng.uniform(0.3, 4), rng.uniform(0, 1)
        ego = Scaled(road, [10.0, 0.0], 0.0, v, target_speed=v0)
        front = Scaled(road, [10.0 + d, 0.0], 0.0, lead)
        expected = np.clip(Scaled.acceleration(ego, ego, front), -q.acc_max, q.acc_max)
        got = idm_acceleration(v, v0, d, v - lead, q.a, q.b, q.acc_max, q.d0, q.time_gap, q.delta)
        assert got == pytest.approx(expected, abs=1e-9)
        free = np.clip(Scaled.acceleration(ego, ego, None), -q.acc_max, q.acc_max)
        assert idm_acceleration(v, v0, math.inf, 0.0, q.a, q.b, q.acc_max, q.d0, q.time_gap,
                                q.delta) == pytest.approx(free)


def _drive(env, steps, reset_seed=None):
    """Drive the expert ``steps`` steps (resetting where an episode ends); yields every info."""
    obs, info = env.reset(seed=reset_seed)
    expert = PurePursuitExpert(env)
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(expert.predict(obs)[0])
        yield info
        if term or trunc:
            obs, info = env.reset()


def test_cars_keep_the_right_of_way_and_never_touch():
    env = gym.make("NerfCity-v0", traffic=12, renderer="flat").unwrapped
    speeds, crashes = [], 0
    for info in _drive(env, 2500, reset_seed=1):
        traffic = env.traffic_state()
        p = traffic.pose[0][traffic.present[0]]
        i, j = np.triu_indices(len(p), 1)
        assert not rectangles_overlap(p[i], p[j], LENGTH, WIDTH).any()
        crashes += bool(info["crashed"])
        speeds.append(traffic.speed[0].mean())
    assert crashes == 0  # the expert under the cruise control never touches a car
    assert np.mean(speeds) > 0.4 * env.config.traffic_speed  # and the traffic flows


def test_the_lanes_hold_as_many_cars_as_traffic_allows():
    for seed in range(3):  # both lanes of a road take cars, and none overlaps another
        env = gym.make("NerfCity-v0", traffic=20, renderer="flat").unwrapped
        env.reset(seed=seed)
        traffic = env.traffic_state()
        i, j = np.triu_indices(20, 1)
        assert traffic.present.all()
        assert not rectangles_overlap(traffic.pose[0][i], traffic.pose[0][j], LENGTH, WIDTH).any()


def test_expert_stops_behind_a_parked_car():
    env = gym.make("NerfCity-v0", traffic=1, renderer="flat").unwrapped
    env.reset(seed=0, options={"start": 0.5, "cars": [(4.3, 0.0)]})  # parked on the lane after the first turn
    infos = list(_drive_no_reset(env, 300))
    assert not any(i["crashed"] for i in infos)
    last = infos[-1]
    assert last["speed"] < 1e-3 and 0.2 < last["gap"] < 0.5 and last["lead_speed"] == 0.0
    # under control="steer_speed" the expert's speed action is the same cruise control
    env = gym.make("NerfCity-v0", traffic=1, renderer="flat", control="steer_speed", min_speed=0.0).unwrapped
    env.reset(seed=0, options={"start": 0.5, "cars": [(4.3, 0.0)]})
    last = list(_drive_no_reset(env, 300))[-1]
    assert last["speed"] < 1e-3 and 0.2 < last["gap"] < 0.5 and not last["crashed"]


def _drive_no_reset(env, steps):
    expert, obs = PurePursuitExpert(env), None
    for _ in range(steps):
        obs, _, term, _, info = env.step(expert.predict(obs)[0])
        yield info
        assert not term


def test_touching_a_car_ends_the_episode_with_the_penalty():
    env = gym.make("NerfCity-v0", traffic=1, renderer="flat", control="steer_speed").unwrapped
    env.reset(seed=0, options={"start": 0.2, "cars": [(1.2, 0.0)]})
    for _ in range(100):
        _, reward, term, _, info = env.step(np.array([0.0, 1.0], np.float32))  # full speed ahead
        if term:
            break
    assert term and info["crashed"] and not info["off_road"] and reward < -env.config.crash_penalty + 2
    assert info["gap"] < 0  # bumpers overlap
    safety = deploy(None, "loop", renderer="flat", traffic=1)  # the expert yields: no collisions
    assert safety["collisions"] == 0


def test_safety_driver_counts_a_collision_as_an_intervention(monkeypatch):
    class Reckless:  # the expert's steering at full speed: it runs into slower cars
        expert: PurePursuitExpert

        def predict(self, obs, episode_start=None, deterministic=True):
            return np.array([self.expert.predict(obs)[0][0], 1.0], np.float32), None

    policy, make = Reckless(), gym.make

    def make_and_watch(*args, **kwargs):  # the expert steers the env that deploy makes
        env = make(*args, **kwargs)
        policy.expert = PurePursuitExpert(env)
        return env

    monkeypatch.setattr(gym, "make", make_and_watch)
    result = deploy(policy, "outer", renderer="flat", control="steer_speed", traffic=8, traffic_speed=0.3, seed=0)
    assert result["collisions"] >= 1 and result["interventions"] >= result["collisions"]


def test_boxes_are_ray_traced_with_depth_and_hidden_behind_nearer_surfaces():
    camera = Camera.from_fov(64, 48, 60.0)
    eye = np.array([0.0, 0.0, 0.05])
    c2w = look_at(eye, eye + [1.0, 0.0, 0.0])[None]
    box = np.array([[[2.0, 0.0, 0.05, 0.0, 0.2, 0.3, 0.04]]])  # its near face, x = 1.8, faces the camera squarely
    rgb, depth = np.zeros((1, 48, 64, 3), np.uint8), np.full((1, 48, 64), np.inf, np.float32)
    depth[0, :, :20] = 1.0  # a wall at 1 m over the left of the image
    draw_boxes(rgb, depth, c2w, camera, box, np.array([[[200, 100, 50]]], np.uint8))
    corners = np.array([[1.8, y, z] for y in (-0.3, 0.3) for z in (0.01, 0.09)])
    uv, _ = project(corners, c2w[0], camera)
    u, v = np.meshgrid(np.arange(64) + 0.5, np.arange(48) + 0.5)
    inside = (u > uv[:, 0].min()) & (u < uv[:, 0].max()) & (v > uv[:, 1].min()) & (v < uv[:, 1].max())
    wall = np.broadcast_to(np.arange(64) < 20, inside.shape)
    visible = inside & ~wall
    hit = np.isfinite(depth[0])
    hit[:, :20] = False
    assert visible.sum() > 20 and np.array_equal(hit, visible)
    assert np.allclose(depth[0][visible], 1.8, atol=1e-5)  # the analytic distance along the viewing axis
    assert (rgb[0][visible] == np.rint(np.array([200, 100, 50]) * 0.8)).all()  # the end face's shade
    assert np.isinf(depth[0][~inside & ~wall]).all() and (depth[0][wall] == 1.0).all()  # the wall hides it


@pytest.mark.parametrize("renderer", RENDERERS)
def test_every_renderer_shows_a_car_where_its_boxes_project(renderer):
    options = {"start": 0.2, "cars": [(1.2, 0.0)]}
    env = gym.make("NerfCity-v0", renderer=renderer, traffic=1, depth=True, max_depth=20.0).unwrapped
    empty = gym.make("NerfCity-v0", renderer=renderer, depth=True, max_depth=20.0).unwrapped
    obs, _ = env.reset(seed=0, options=options)
    base, _ = empty.reset(seed=0, options={"start": 0.2})
    changed = (obs["rgb"] != base["rgb"]).any(-1)
    poses = env.traffic_state().pose
    boxes = car_boxes(*(poses[..., k] for k in range(3)), np.ones((1, 1), bool), LENGTH, WIDTH)
    corners = []
    for x, y, z, yaw, hl, hw, hh in boxes[0]:
        for lx in (-hl, hl):
            for ly in (-hw, hw):
                for lz in (-hh, hh):
                    corners.append([x + lx * np.cos(yaw) - ly * np.sin(yaw), y + lx * np.sin(yaw) + ly * np.cos(yaw),
                                    z + lz])
    uv, dist = project(np.array(corners), env.camera_poses()[0], env.camera)
    lo, hi = uv.min(0), uv.max(0)
    rows, cols = np.nonzero(changed)
    assert changed.sum() > 30
    assert (cols + 0.5 >= lo[0]).all() and (cols + 0.5 <= hi[0]).all()
    assert (rows + 0.5 >= lo[1]).all() and (rows + 0.5 <= hi[1]).all()
    metres = obs["depth"][..., 0] / 255 * 20.0
    assert (metres[changed] <= base["depth"][..., 0][changed] / 255 * 20.0 + 0.1).all()
    assert dist.min() - 0.1 < metres[changed].min() and metres[changed].max() < dist.max() + 0.1


def test_a_house_hides_a_car_behind_it():
    pose, cars = (1.25, -0.22, np.pi / 2), [(7.66, 0.0)]  # facing north into a block; a car parked beyond its houses
    changed = {}
    for renderer in RENDERERS:
        options = {"renderer": renderer, "width": 128, "height": 128}
        busy = gym.make("NerfCity-v0", traffic=1, **options).unwrapped
        empty = gym.make("NerfCity-v0", **options).unwrapped
        seen, _ = busy.reset(seed=0, options={"pose": pose, "cars": cars})
        base, _ = empty.reset(seed=0, options={"pose": pose})
        changed[renderer] = int((seen != base).any(-1).sum())
    assert changed["flat"] > 10  # no houses: the car is in view
    assert changed["reference"] == changed["surface"] == changed["volumetric"] == 0  # the houses hide it


def test_map_draws_the_other_cars():
    env = gym.make("NerfCity-v0", renderer="flat", traffic=3, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    view = env.unwrapped
    traffic = view.traffic_state()
    here = traffic.present[0]
    assert here.sum() == 3
    for (x, y, _), colour in zip(traffic.pose[0][here], traffic.colour[0][here], strict=True):
        px = MapView(view.scene, view.route).px(np.array([[x, y]]))[0]
        assert (frame[px[1], px[0]] == colour).all()


def test_cars_leave_at_a_dead_end_and_respawn_away_from_the_car(tmp_path):
    net = RoadNetwork()
    net.add_lane("a>b:o", "a>b:i", StraightLane([0.0, 0.0], [12.0, 0.0], width=0.45))
    save_road_network(tmp_path / "road_network.json", net, {})
    env = gym.make("NerfCity-v0", scene=str(tmp_path), renderer="flat", route=["a", "b"], traffic=2).unwrapped
    env.reset(seed=0, options={"start": 0.0, "cars": [(11.0, 0.5)]})  # 0.5 m/s, 1 m before the dead end
    x, respawned = env.traffic_state().pose[0, 0, 0], []
    for _ in range(40):
        env.step(np.zeros(1, np.float32))
        traffic = env.traffic_state()
        poses = traffic.pose
        assert traffic.present.all()
        if poses[0, 0, 0] < x - 0.3:  # it left at the dead end and came back elsewhere
            ego = env.car_state()
            respawned.append(math.hypot(poses[0, 0, 0] - ego.x[0], poses[0, 0, 1] - ego.y[0]))
        x = poses[0, 0, 0]
    assert respawned and min(respawned) > SPAWN_DISTANCE


def test_same_seed_same_traffic():
    def run(seed):
        env = gym.make("NerfCity-v0", traffic=6, renderer="flat").unwrapped
        return np.stack([np.concatenate([i["pose"], env.traffic_state().pose.ravel()])
                         for i in _drive(env, 150, reset_seed=seed)])

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_vector_env_runs_traffic_as_single_envs_do():
    n, options = 3, {"traffic": 5, "renderer": "flat", "control": "steer_speed"}
    venv = gym.make_vec("NerfCity-v0", num_envs=n, **options)
    singles = [gym.make("NerfCity-v0", **options) for _ in range(n)]
    rng = np.random.default_rng(0)
    vobs, _ = venv.reset(seed=10)
    sobs = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    done, ends = [False] * n, 0
    for _ in range(150):
        assert np.array_equal(vobs, np.stack(sobs))
        actions = np.concatenate([rng.uniform(-0.3, 0.3, (n, 1)), rng.uniform(0, 1, (n, 1))], 1).astype(np.float32)
        vobs, vrew, vterm, _, vinfo = venv.step(actions)
        for i, e in enumerate(singles):
            if done[i]:
                sobs[i], _ = e.reset()
                done[i] = False
                continue
            sobs[i], r, term, _, info = e.step(actions[i])
            assert r == pytest.approx(vrew[i]) and term == vterm[i] and info["gap"] == vinfo["gap"][i]
            done[i], ends = term, ends + term
    assert ends >= 1


@pytest.mark.parametrize("mode", [{}, {"depth": True, "state": True, "control": "steer_speed", "min_speed": 0.0}],
                         ids=["rgb", "all"])
def test_checkers_pass_without_warnings_with_traffic(mode):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("NerfCity-v0", traffic=4, render_mode="rgb_array", **mode).unwrapped)
        sb3_check_env(gym.make("NerfCity-v0", traffic=4, **mode).unwrapped)


def test_bad_traffic_options_are_refused():
    for bad in (-1, 1.5, True, "8"):
        with pytest.raises(ConfigError, match="traffic="):
            gym.make("NerfCity-v0", traffic=bad)
    with pytest.raises(ConfigError, match=r"traffic=1000, expected at most \d+"):
        gym.make("NerfCity-v0", traffic=1000)
    with pytest.raises(ConfigError, match="traffic_speed"):
        gym.make("NerfCity-v0", traffic=2, traffic_speed=0.0)
    env = gym.make("NerfCity-v0", traffic=1, renderer="flat")
    for cars in ([(1.0, 0.0), (2.0, 0.0)], [(-1.0, 0.0)], [(1.0, -0.5)], [(1e6, 0.0)], "x"):
        with pytest.raises(ConfigError, match="option 'cars'"):
            env.reset(options={"cars": cars})


def test_a_car_crosses_two_intersections_closer_than_its_length(tmp_path):
    """Two side streets meet a main street 2 m apart (common on real maps: Aguascalientes has over a thousand
    road pieces shorter than a passenger car). A car waiting on the first intersection's connector for the second
    has its stop line behind its front, on no road lane: it must still ask for, and be given, the second."""
    from nerfgym.envs.flow import move, next_stop, right_of_way
    from nerfgym.envs.lanes import lane_map
    from nerfgym.envs.traffic import MARGIN
    from nerfgym.ingest.geo import LocalFrame
    from nerfgym.ingest.network import osm_road_network
    from nerfgym.ingest.osm import read_osm, write_osm

    frame, path = LocalFrame(52.52, 13.405), tmp_path / "m.osm"
    nodes = {1: (-60.0, 0.0), 2: (0.0, 0.0), 3: (2.0, 0.0), 4: (60.0, 0.0), 5: (0.0, 60.0), 6: (2.0, -60.0)}
    ways = [(1, [1, 2, 3, 4], {"highway": "residential"}), (2, [2, 5], {"highway": "residential"}),
            (3, [3, 6], {"highway": "residential"})]
    write_osm(path, frame, {k: np.array(v) for k, v in nodes.items()}, ways)
    net = osm_road_network(read_osm(path, frame))
    length, width, scale = 4.5, 1.8, 10.0
    m = lane_map(net, length, width, scale)
    c1, r, c2 = (m.ids[("1>2:i", "2>3:o", 0)], m.ids[("2>3:o", "2>3:i", 0)], m.ids[("2>3:i", "3>4:o", 0)])
    assert m.connector[c1] and not m.connector[r] and m.connector[c2] and m.length[r] < length / 2
    q, margin = IDM.scaled(length), MARGIN * scale
    # at rest where a car stops for the second connector's stop line: on the first connector
    s0 = m.length[c1] + m.length[r] - length / 2 - margin
    assert 0 < s0 < m.length[c1] and next_stop(c1, s0, np.array([r, c2]), m.length, m.connector)[0] == c2
    lane, s, v, v0 = np.array([[c1]]), np.array([[s0]]), np.zeros((1, 1)), np.full((1, 1), 10.0)
    route, grant, present = np.array([[[r, c2]]]), np.array([[c1]]), np.ones((1, 1), bool)
    acc, gap, lead_v, wait = (np.zeros((1, 1)) for _ in range(4))
    for _ in range(100):
        right_of_way(lane, s, v, v0, route, grant, present, m.length, m.connector, m.conflict, length, margin,
                     10 * length, q.a, q.b, q.acc_max, q.d0, q.time_gap, q.delta, acc, gap, lead_v)
        move(lane, s, v, v0, route, acc, wait, present, m.length, m.succ, np.zeros((1, 1)), 0.1)
    assert lane[0, 0] not in (c1, r), "the car never left the first intersection"
