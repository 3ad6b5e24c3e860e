"""A user's own data: roads from OpenStreetMap, the world frame on the Earth (and, slow, poses from images)."""

from __future__ import annotations

import numpy as np
import pytest

from nerfgym.errors import ArtifactError, ConfigError, DatasetError
from nerfgym.ingest.geo import LocalFrame
from nerfgym.ingest.network import osm_road_network
from nerfgym.ingest.osm import read_osm, town_osm, way_lanes, write_osm
from nerfgym.town import TownConfig
from nerfgym.town.roads import PolylineLane, build_road_network, lane_indices, load_road_network, on_road
from nerfgym.town.routes import NAMED_ROUTES, Route

FRAME = LocalFrame(42.3601, -71.0942)  # a chosen latitude and longitude


def test_the_local_frame_is_metres_east_and_north_and_inverts():
    xy = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [-350.0, 220.0]])
    lat, lon = FRAME.to_geodetic(xy)
    assert lat[0] == pytest.approx(FRAME.lat) and lon[0] == pytest.approx(FRAME.lon)
    assert lat[1] == pytest.approx(FRAME.lat, abs=1e-6) and lon[1] > FRAME.lon  # east
    assert lat[2] > FRAME.lat and lon[2] == pytest.approx(FRAME.lon, abs=1e-9)  # north
    assert np.abs(FRAME.to_local(lat, lon) - xy).max() < 1e-6
    # 100 m north is 100 m on the ellipsoid: 0.000899 deg of latitude here
    assert (lat[2] - FRAME.lat) * 111_085 == pytest.approx(100, rel=2e-3)
    with pytest.raises(ConfigError, match="--origin"):
        LocalFrame.parse("42.3")


@pytest.fixture(scope="module")
def town_roads(tmp_path_factory):
    """The reference town's roads written as OSM around FRAME, read back, and the names' map."""
    path = tmp_path_factory.mktemp("osm") / "town.osm"
    config = TownConfig()
    ids = town_osm(path, config, FRAME)
    roads = read_osm(path, FRAME)
    return build_road_network(config), osm_road_network(roads), {k: str(v) for k, v in ids.items()}, roads


def _renamed(node: str, names: dict[str, str]) -> str:
    ab, end = node.split(":")
    a, b = ab.split(">")
    return f"{names[a]}>{names[b]}:{end}"


def test_the_reference_towns_roads_come_back_from_osm_within_5_cm(town_roads):
    ref, net, names, roads = town_roads
    assert roads.skipped == {"footway": 1}  # the footway is no road
    assert len(lane_indices(net)) == len(lane_indices(ref))
    worst = 0.0
    for u, v, k in lane_indices(ref):
        mine, theirs = ref.get_lane((u, v, k)), net.get_lane((_renamed(u, names), _renamed(v, names), k))
        pts = np.array([mine.position(s, 0.0) for s in np.linspace(0, mine.length, 40)])
        dense = np.array([theirs.position(s, 0.0) for s in np.linspace(0, theirs.length, 1500)])
        worst = max(worst, np.sqrt(((pts[:, None] - dense[None]) ** 2).sum(-1)).min(1).max(),
                    abs(mine.length - theirs.length))
    assert worst < 0.05


@pytest.mark.parametrize("name", sorted(NAMED_ROUTES))
def test_the_same_routes_drive_through_the_osm_node_ids(town_roads, name):
    ref, net, names, _ = town_roads
    a = Route.build(ref, name)
    b = Route.build(net, [names[n] for n in NAMED_ROUTES[name]])
    assert b.length == pytest.approx(a.length, abs=0.05)
    s = np.linspace(0, a.length, 200)
    assert np.abs(a.at(s)[0] - b.at(s)[0]).max() < 0.05


def test_a_route_from_a_to_b_takes_the_shortest_way(town_roads):
    ref, net, names, _ = town_roads
    route = Route.build(net, [names["0,0"], names["2,2"]])
    # two blocks east and two north, however it turns: 4 blocks less the corners the turns cut
    assert route.length < 4 * TownConfig().block
    assert route.lanes[0][0].startswith(f"{names['0,0']}>") and route.lanes[-1][1].endswith(f">{names['2,2']}:i")
    with pytest.raises(ConfigError, match="no road reaches intersection '99'"):
        Route.build(net, [names["0,0"], "99"])


def test_a_map_way_with_a_bend_lanes_and_tags(tmp_path):
    """A one-way, three-lane road with a bend, and a two-way road without tags meeting it."""
    nodes = {1: np.array([0.0, 0.0]), 2: np.array([40.0, 0.0]), 3: np.array([80.0, 30.0]), 4: np.array([40.0, -50.0])}
    ways = [(10, [1, 2, 3], {"highway": "primary", "oneway": "yes", "lanes": "3", "width": "10.5 m"}),
            (11, [2, 4], {"highway": "residential"})]
    path = tmp_path / "bend.osm"
    write_osm(path, FRAME, nodes, ways)
    net = osm_road_network(read_osm(path, FRAME))
    assert len(net.graph["1>2:o"]["1>2:i"]) == 3 and "2>1:o" not in net.graph  # one way, three lanes
    assert len(net.graph["2>3:o"]["2>3:i"]) == 3
    for a, b in (("2", "4"), ("4", "2")):  # two way, one lane each, 3 m (a residential lane)
        assert net.get_lane((f"{a}>{b}:o", f"{a}>{b}:i", 0)).width_at(0) == pytest.approx(3.0)
    lanes = net.graph["1>2:o"]["1>2:i"]
    offsets = sorted(float(lane.position(5.0, 0)[1]) for lane in lanes)  # centred on the way, 3.5 m apart
    assert offsets == pytest.approx([-3.5, 0.0, 3.5], abs=0.02)
    connector = net.graph["1>2:i"]["2>3:o"][0]  # the bend is a curved connector
    assert isinstance(connector, PolylineLane)
    assert on_road(net, np.array([[20.0, 0.2], [60.0, 15.0], [20.0, 30.0]])).tolist() == [True, True, False]
    assert Route.build(net, ["1", "4"]).length > 40  # 1 -> 2 then right, south to 4


def test_the_road_network_json_round_trips_polyline_lanes(tmp_path, town_roads):
    from nerfgym.cli import main

    _, net, _, roads = town_roads
    out = tmp_path / "mycity" / "road_network.json"
    assert main(["roads", "--osm", str(roads.path), "--out", str(out), "--origin", f"{FRAME.lat},{FRAME.lon}"]) == 0
    again = load_road_network(out)
    assert lane_indices(again) == lane_indices(net)
    assert out.with_suffix(".png").is_file()
    for idx in lane_indices(net)[:20]:
        a, b = net.get_lane(idx), again.get_lane(idx)
        assert type(a) is type(b) and np.allclose(a.position(a.length / 3, 0.1), b.position(a.length / 3, 0.1))


def test_bad_osm_files_name_the_file_and_write_nothing(tmp_path, capsys):
    from nerfgym.cli import main

    out = tmp_path / "road_network.json"
    empty = tmp_path / "no_roads.osm"
    write_osm(empty, FRAME, {1: np.zeros(2), 2: np.ones(2)}, [(5, [1, 2], {"highway": "footway"})])
    broken = tmp_path / "broken.osm"
    broken.write_text("<osm version='0.6'><way id='1'><nd ref='7'/><nd ref='8'/><tag k='highway' "
                      "v='residential'/></way></osm>")
    garbage = tmp_path / "garbage.osm"
    garbage.write_text("not xml <<")
    cases = [(empty, "no drivable roads.*found footway x1"), (broken, "refers to a node the file does not hold"),
             (garbage, "not readable as an OpenStreetMap file"), (tmp_path / "missing.osm", "file not found")]
    for path, message in cases:
        with pytest.raises(ArtifactError, match=message):
            read_osm(path)
        assert main(["roads", "--osm", str(path), "--out", str(out)]) == 2
        assert str(path) in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob("*.tmp*"))


def test_bad_options_are_refused(town_roads):
    for option in ({"lane_width": -1.0}, {"lane_width": 0.0}, {"corner_radius": -0.1}):
        with pytest.raises(ConfigError, match=next(iter(option))):
            osm_road_network(town_roads[3], **option)


def test_way_tags_fall_back_to_the_defaults():
    assert way_lanes({"highway": "residential"}) == (1, 1, 3.0)
    assert way_lanes({"highway": "motorway", "lanes": "3"}) == (3, 0, 3.6)  # a motorway is one way
    assert way_lanes({"highway": "primary", "oneway": "-1", "lanes": "2"}) == (0, 2, 3.5)
    assert way_lanes({"highway": "secondary", "lanes": "2;3", "width": "wide"}) == (1, 1, 3.25)
    assert way_lanes({"highway": "tertiary", "lanes": "4", "lanes:forward": "3", "width": "14"}) == (3, 1, 3.5)


# -- poses from images -------------------------------------------------------------------------------------------

def _similarity(rng):
    from nerfgym.cameras import rotation_from_axis_angle

    return float(rng.uniform(0.2, 5.0)), rotation_from_axis_angle(rng.normal(size=3)), rng.normal(0, 10, 3)


def test_umeyama_recovers_a_similarity():
    from nerfgym.ingest.align import umeyama

    rng = np.random.default_rng(0)
    src = rng.normal(size=(30, 3))
    s, r, t = _similarity(rng)
    got = umeyama(src, s * src @ r.T + t)
    assert got[0] == pytest.approx(s, rel=1e-9)
    assert np.allclose(got[1], r, atol=1e-9) and np.allclose(got[2], t, atol=1e-9)


def test_gps_that_disagrees_with_the_reconstruction_is_refused():
    """Levelled camera centres against GPS positions horizontally; the altitudes, however wrong, play no part."""
    from nerfgym.ingest.align import gps_similarity

    rng = np.random.default_rng(1)
    flat = rng.uniform(-1, 1, (40, 3))
    names = [f"frame_{k:05d}.png" for k in range(40)]
    s, a = 3.0, 0.7
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    truth = s * flat[:, :2] @ rot.T + [5.0, -2.0]
    noisy = {n: np.array([*(p + rng.normal(0, 0.02 * s, 2)), 100.0 * k])  # the altitude drifting 100 m a frame
             for k, (n, p) in enumerate(zip(names, truth, strict=True))}
    got = gps_similarity(names, flat, noisy, 0.25)
    assert got[0] == pytest.approx(s, rel=0.02) and np.allclose(got[1], rot, atol=0.02) and got[3] < 0.1 * s
    shuffled = dict(zip(names, rng.permutation(list(noisy.values())), strict=True))  # matched to the wrong images
    with pytest.raises(DatasetError, match="disagree with the reconstruction.*--gps-tolerance"):
        gps_similarity(names, flat, shuffled, 0.25, "gps.csv")
    with pytest.raises(DatasetError, match="positions for 2 of the 40"):
        gps_similarity(names, flat, {n: noisy[n] for n in names[:2]}, 0.25)


def test_the_ground_plane_is_found_under_roofs_and_trees():
    from nerfgym.ingest.align import ground_plane

    rng = np.random.default_rng(2)
    ground = np.column_stack([rng.uniform(-5, 5, (600, 2)), rng.normal(0, 0.002, 600)])
    roofs = np.column_stack([rng.uniform(-1, 1, (300, 2)), np.full(300, 0.6)])  # one big flat roof
    trees = rng.normal([2, 2, 0.4], 0.2, (200, 3))
    tilt = np.array([[1, 0, 0], [0, np.cos(0.1), -np.sin(0.1)], [0, np.sin(0.1), np.cos(0.1)]])
    n, d, share = ground_plane(np.vstack([ground, roofs, trees]) @ tilt.T + [0, 0, 3.0], np.array([0, 0, 1.0]),
                               0.01, rng)
    assert np.degrees(np.arccos(n @ tilt[:, 2])) < 0.1 and d == pytest.approx(3.0 * n[2], abs=0.002)
    assert share == pytest.approx(600 / 1100, abs=0.02)


def test_bad_image_folders_and_gps_files_name_what_is_wrong(tmp_path):
    from nerfgym.ingest.gps import read_gps, to_world
    from nerfgym.ingest.sfm import list_images
    from nerfgym.io import write_png

    folder = tmp_path / "images"
    for k, (w, h) in enumerate([(64, 48), (64, 48), (80, 60)]):
        write_png(folder / f"img{k}.png", np.zeros((h, w, 3), np.uint8))
    with pytest.raises(DatasetError, match="mixed sizes: img2.png is 80 x 60, img0.png is 64 x 48"):
        list_images(folder)
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="found 0 images"):
        list_images(tmp_path / "empty")
    gps = tmp_path / "gps.csv"
    for text, message in (("a,b,c\n1,2,3\n", "expected a CSV header"), ("name,x,y,z\nimg0.png,1,oops,3\n",
                                                                         "row 2: expected numbers"),
                          ("name,x,y,z\nimg0.png,1,nan,3\n", "row 2: NaN")):
        gps.write_text(text)
        with pytest.raises(DatasetError, match=message):
            read_gps(gps)
    gps.write_text("name,lat,lon,alt\nimg0.png,42.3601,-71.0942,12.5\nimg1.png,42.3603,-71.0940,12.5\n")
    positions, geodetic = read_gps(gps)
    assert geodetic
    world, origin = to_world(positions, geodetic, LocalFrame(42.3601, -71.0942, 10.0), "gps.csv")
    assert np.allclose(world["img0.png"], [0, 0, 2.5], atol=1e-6) and origin.alt == 10.0
    world, origin = to_world(positions, geodetic, None, "gps.csv")  # no origin: the positions' centre
    assert (origin.lat, origin.lon) == pytest.approx((42.3602, -71.0941)) and np.allclose(
        world["img0.png"] + world["img1.png"], [0, 0, 25.0], atol=1e-3)
    for wrong, message in (("-71.0942,42.3601", "looks like LON,LAT"), ("42.9,-71.0942", "off the GPS positions")):
        with pytest.raises(ConfigError, match=f"gps.csv: origin={wrong}.*{message}"):
            to_world(positions, geodetic, LocalFrame.parse(wrong), "gps.csv")


def test_a_capture_that_structure_from_motion_cannot_register_is_refused(tmp_path):
    """Images of noise share no structure: nothing registers, the error says how many did, nothing is written."""
    from nerfgym.cli import main
    from nerfgym.io import write_png

    rng = np.random.default_rng(3)
    for k in range(4):
        write_png(tmp_path / "images" / f"noise{k}.png", rng.integers(0, 255, (96, 128, 3), dtype=np.uint8))
    gps = tmp_path / "gps.csv"
    gps.write_text("name,x,y,z\n" + "".join(f"noise{k}.png,{k},0,3\n" for k in range(4)))
    assert main(["poses", str(tmp_path / "images"), "--out", str(tmp_path / "ds"), "--gps", str(gps)]) == 2
    assert sorted(p.name for p in (tmp_path / "ds").iterdir()) == []


def test_gps_pairs_match_each_image_with_its_nearest():
    from nerfgym.ingest.gps import gps_pairs

    names = [f"img{k}.png" for k in range(10)]
    positions = {n: np.array([float(k), 0.0, 3.0]) for k, n in enumerate(names[:9])}  # a line; img9 has no GPS
    pairs = gps_pairs(positions, names, 2)
    assert ("img0.png", "img1.png") in pairs and ("img0.png", "img2.png") in pairs
    assert ("img0.png", "img3.png") not in pairs  # three along: not among img0's two nearest, nor img3's
    assert sum("img9.png" in p for p in pairs) == 9  # without a position: matched with every image
    assert len(set(pairs)) == len(pairs) and all(a < b for a, b in pairs)
    # two flight lines 1 m apart, the second flown later, its GPS altitude drifted 100 m: still neighbours
    lines = {f"{line}{k}.png": np.array([float(k), float(line == "b"), 3.0 + 100 * (line == "b")])
             for line in "ab" for k in range(5)}
    assert ("a2.png", "b2.png") in gps_pairs(lines, sorted(lines), 3)


def test_poses_needs_a_scale_and_checks_its_flags(tmp_path, capsys):
    from nerfgym.cli import main
    from nerfgym.io import write_png

    for k in range(3):
        write_png(tmp_path / "images" / f"img{k}.png", np.zeros((48, 64, 3), np.uint8))
    assert main(["poses", str(tmp_path / "images"), "--out", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert "--gps FILE, or --known-distance" in err and err.count("nerfgym poses:") == 1  # one prefix
    with pytest.raises(SystemExit):
        main(["poses", str(tmp_path / "images"), "--out", str(tmp_path / "ds"), "--known-distance", "img0.png",
              "img1.png", "ten"])
    assert "expected IMAGE_A IMAGE_B METRES" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["poses", str(tmp_path / "images"), "--out", str(tmp_path / "ds"), "--downscale", "0"])
    assert not (tmp_path / "ds" / "transforms.json").exists()


def _scene(rng):
    """Drone cameras over a town-sized patch of ground with a few roofs, in the world frame."""
    from nerfgym.cameras import look_at

    eyes = np.column_stack([rng.uniform(0, 6, (40, 2)), rng.uniform(2.3, 2.8, 40)])
    c2w = np.stack([look_at(e, np.array([*(e[:2] + rng.normal(0, 1, 2)), 0.0])) for e in eyes])
    ground = np.column_stack([rng.uniform(-1, 7, (800, 2)), np.zeros(800)])
    roofs = np.column_stack([rng.uniform(2, 3, (200, 2)), np.full(200, 0.5)])
    return c2w, np.vstack([ground, roofs])


def _moved(c2w, points, s, r, t):
    """The same scene in another frame, as structure from motion leaves it: x -> (R x + t) / s."""
    moved = c2w.copy()
    moved[:, :3, :3] = r @ c2w[:, :3, :3]
    moved[:, :3, 3] = (c2w[:, :3, 3] @ r.T + t) / s
    return moved, (points @ r.T + t) / s


def test_align_puts_a_reconstruction_in_the_world_frame_by_gps_or_a_known_distance():
    from nerfgym.field.evaluate import pose_errors
    from nerfgym.ingest.align import align

    rng = np.random.default_rng(4)
    c2w, points = _scene(rng)
    names = [f"img{k}.png" for k in range(len(c2w))]
    s, r, t = _similarity(rng)
    rec_c2w, rec_points = _moved(c2w, points, s, r, t)
    gps = {n: p + rng.normal(0, 0.01, 3) for n, p in zip(names, c2w[:, :3, 3], strict=True)}
    poses, pts, scale, median, share = align(rec_c2w, rec_points, names, gps, None)
    errors = pose_errors(poses, c2w)
    assert errors["position_m"] < 0.01 and errors["rotation_deg"] < 0.2
    assert scale == pytest.approx(s, rel=0.01) and median < 0.03 and share == pytest.approx(0.8, abs=0.01)
    assert np.abs(pts[:800, 2]).max() < 1e-6  # the ground is at z = 0

    distance = float(np.linalg.norm(c2w[0, :3, 3] - c2w[7, :3, 3]))
    poses, pts, scale, median, _ = align(rec_c2w, rec_points, names, None, ("img0.png", "img7.png", distance))
    assert median is None and scale == pytest.approx(s, rel=1e-6)
    assert np.allclose(poses[:, 2, 3], c2w[:, 2, 3], atol=1e-6)  # heights above the ground, and level
    assert np.allclose(poses[:, 2, :3], c2w[:, 2, :3], atol=1e-6)
    d = lambda x: np.linalg.norm(x[:, None, :3, 3] - x[None, :, :3, 3], axis=-1)  # noqa: E731
    assert np.allclose(d(poses), d(c2w), atol=1e-6)


def test_gps_altitudes_that_drift_do_not_tilt_the_reconstruction():
    """A camera's own GPS whose altitude climbs through the flight (caliterra: 114 m in 2.5 minutes): placed by
    latitude and longitude and levelled by the ground, the poses are those of exact GPS."""
    from nerfgym.field.evaluate import pose_errors
    from nerfgym.ingest.align import align

    rng = np.random.default_rng(5)
    c2w, points = _scene(rng)
    names = [f"img{k}.png" for k in range(len(c2w))]
    rec_c2w, rec_points = _moved(c2w, points, *_similarity(rng))
    gps = {n: p + [*rng.normal(0, 0.01, 2), 0.5 * k] for k, (n, p) in enumerate(zip(names, c2w[:, :3, 3], strict=True))}
    poses, pts, _, median, _ = align(rec_c2w, rec_points, names, gps, None)
    errors = pose_errors(poses, c2w)
    assert errors["position_m"] < 0.02 and errors["rotation_deg"] < 0.3 and median < 0.03
    assert np.abs(pts[:800, 2]).max() < 1e-6


def test_the_scene_box_holds_what_the_cameras_see_even_where_the_points_do_not():
    """Nadir cameras 40 m up over points all near the ground (structure from motion misses the trees): the box
    covers each image's footprint and reaches half the cameras' height; a shore below the ground is inside."""
    from nerfgym.cameras import Camera, look_at
    from nerfgym.ingest.align import scene_box

    camera = Camera.from_fov(800, 450, 80.0)
    eyes = np.array([[x, y, 40.0] for x in (0.0, 20.0) for y in (0.0, 20.0)])
    poses = np.stack([look_at(e, e - [0.0, -1e-3, 40.0]) for e in eyes])
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(0, 20, (500, 2)), rng.normal(0, 0.1, 500)])
    points[:20, 2] = -3.0  # a shore
    lo, hi = np.array(scene_box(poses, camera, points))
    half_width = 40.0 * np.tan(np.radians(40.0))  # 33.6 m to each side of a camera
    assert lo[0] == pytest.approx(-half_width, abs=0.5) and hi[0] == pytest.approx(20 + half_width, abs=0.5)
    assert hi[2] == pytest.approx(20.0, abs=0.1) and lo[2] == pytest.approx(-3.6, abs=0.1)
