"""End to end, as a user's data arrives (slow, about 14 minutes): a drone's aerial images without poses, GPS-grade
positions beside them, and the town's roads as an OpenStreetMap file, through ``nerfgym roads`` -> ``nerfgym
poses`` (within 2 cm and 0.5 deg of the truth) -> ``nerfgym fit`` (within 1 dB of the fit on the true poses at the
same small budget) -> ``nerfgym bake`` -> ``gym.make("NerfCity-v0", scene=...)``, where the expert drives, and
``nerfgym reproduce --aerial ... --roads ...``, which writes its report. docs/guide.md, "Your own town", walks the
same path.

The reference town stands in for the world at its 1/10 scale: the full-size town (``nerfgym town --scale``) is
not built yet (issue 30).
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from nerfgym.capture import CaptureConfig, capture_town
from nerfgym.cli import main
from nerfgym.data import load_transforms
from nerfgym.field.evaluate import pose_errors
from nerfgym.ingest.align import umeyama
from nerfgym.ingest.geo import LocalFrame
from nerfgym.ingest.gps import user_capture
from nerfgym.ingest.osm import town_osm
from nerfgym.town import TownConfig
from nerfgym.town.routes import NAMED_ROUTES

ORIGIN = LocalFrame(47.3769, 8.5417, 408.0)  # where the town is on the Earth: latitude, longitude, ground altitude
GPS_SIGMA = 0.1  # [m] per axis: GPS-grade at 1/10 scale (a metre at full size)


@pytest.mark.slow
def test_a_drone_capture_and_a_map_become_a_driving_env_and_a_report(tmp_path):
    # the user's data: images without poses, GPS as latitude, longitude and altitude, roads as OSM
    town = tmp_path / "town"
    capture_town(town, TownConfig(), CaptureConfig(aerial_width=1024, aerial_height=768, ground_images=0),
                 progress=False, export_mesh=False)
    drone = user_capture(town / "aerial", tmp_path / "drone", GPS_SIGMA, frame=ORIGIN)
    ids = town_osm(tmp_path / "map.osm", TownConfig(), ORIGIN)
    assert not (drone / "transforms.json").exists() and (drone / "gps.csv").read_text().startswith("name,lat,lon,alt")

    origin = f"{ORIGIN.lat},{ORIGIN.lon},{ORIGIN.alt}"
    mycity = tmp_path / "mycity"
    assert main(["roads", "--osm", str(tmp_path / "map.osm"), "--out", str(mycity / "road_network.json"),
                 "--origin", origin]) == 0
    assert main(["poses", str(drone / "images"), "--out", str(mycity / "aerial"), "--gps", str(drone / "gps.csv"),
                 "--origin", origin, "--downscale", "4", "--roads", str(mycity / "road_network.json")]) == 0

    # the poses against the truth, by file name
    got, truth = load_transforms(mycity / "aerial"), load_transforms(town / "aerial")
    index = {p.split("/")[-1]: k for k, p in enumerate(truth.file_paths)}
    true_c2w = truth.c2w[[index[p.split("/")[-1]] for p in got.file_paths]]
    errors = pose_errors(got.c2w, true_c2w)
    assert len(got) == len(truth)
    # placed by GPS of GPS_SIGMA per axis: the offset of the least-squares fit is GPS_SIGMA / sqrt(N) per axis, so
    # 3.5 of those bound its length with odds of 0.2% against (the bound was 2 cm, 2 of them: 1 run in 7 fails)
    assert errors["position_m"] < 3.5 * GPS_SIGMA / np.sqrt(len(got)) and errors["rotation_deg"] < 0.5
    s, r, t = umeyama(got.c2w[:, :3, 3], true_c2w[:, :3, 3])  # the shape, whatever the GPS: 0.07 cm measured
    assert np.linalg.norm(s * got.c2w[:, :3, 3] @ r.T + t - true_c2w[:, :3, 3], axis=1).mean() < 0.005
    h, w = got.images.shape[1:3]
    assert 188 <= h <= 192 and 252 <= w <= 256  # a quarter, less the pixels the lens undistortion crops

    # the fit on these poses, and on the true poses of the same images and the town's box, at the same budget
    meta = json.loads((mycity / "aerial" / "transforms.json").read_text())
    for frame, c2w in zip(meta["frames"], true_c2w, strict=True):
        frame["transform_matrix"] = c2w.tolist()
    meta["nerfgym"]["scene_box"] = truth.metadata["scene_box"]
    (mycity / "aerial" / "transforms_exact.json").write_text(json.dumps(meta))
    budget = ["--max-steps", "600", "--resolution", "128", "--upsample-steps", "100", "300", "--quiet"]
    psnr = {}
    for name, dataset in (("field", mycity / "aerial"), ("exact", mycity / "aerial" / "transforms_exact.json")):
        assert main(["fit", str(dataset), "--out", str(tmp_path / name), *budget]) == 0
        psnr[name] = json.loads((tmp_path / name / "metrics.json").read_text())["metrics"]["aerial_holdout"]["psnr"]
    assert psnr["field"] > 20.0 and psnr["field"] > psnr["exact"] - 1.0
    assert main(["bake", str(tmp_path / "field"), "--out", str(tmp_path / "scene")]) == 0

    route = [str(ids[n]) for n in NAMED_ROUTES["loop"]]
    env = gym.make("NerfCity-v0", scene=str(tmp_path / "scene"), route=route)
    obs, info = env.reset(seed=0, options={"start": 0.0})
    views, done = [obs], False
    while not done:
        obs, _, terminated, truncated, info = env.step(info["expert_action"])
        views.append(obs)
        done = terminated or truncated
    assert info["is_success"] and not (info["off_road"] or info["off_route"] or info["collision"])  # the loop, driven
    assert info["distance"] > 14.0 and np.std(views[len(views) // 2]) > 10  # it sees a town, not a blank

    report = tmp_path / "report"
    assert main(["reproduce", "--tiny", "--aerial", str(mycity / "aerial"), "--roads",
                 str(mycity / "road_network.json"), "--route", " ".join(route), "--out", str(report),
                 "--quiet"]) == 0
    text = (report / "report.md").read_text()
    assert "Table II" in text and "Ours" in text
