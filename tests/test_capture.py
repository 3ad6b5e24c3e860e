import json

import numpy as np
import pytest

from nerfgym.cameras import camera_rays, project
from nerfgym.capture import capture_town
from nerfgym.data import load_transforms
from nerfgym.io import read_png
from nerfgym.town import TownConfig


def test_town_folder_layout(tiny_capture, tiny_config):
    for name in ["scene.json", "road_network.json", "aerial/transforms.json", "ground/transforms.json",
                 "aerial/road_network.json", "ground/scene.json", "preview/map.png", "preview/contact_sheet.png"]:
        assert (tiny_capture / name).is_file(), name
    meta = json.loads((tiny_capture / "aerial" / "transforms.json").read_text())
    assert meta["nerfgym"]["format_version"] == 1
    assert meta["nerfgym"]["config"]["capture"]["lawnmower"] == tiny_config.lawnmower
    assert {"fl_x", "fl_y", "cx", "cy", "w", "h", "camera_model", "frames"} <= set(meta)
    assert {"file_path", "transform_matrix", "depth_file_path"} <= set(meta["frames"][0])
    assert len(meta["frames"]) == tiny_config.lawnmower**2 + tiny_config.orbit


def test_write_then_load_gives_identical_poses_and_K(tiny_capture):
    meta = json.loads((tiny_capture / "aerial" / "transforms.json").read_text())
    ds = load_transforms(tiny_capture / "aerial")
    assert np.array_equal(ds.c2w, np.array([f["transform_matrix"] for f in meta["frames"]]))
    assert np.array_equal(ds.K[0], [[meta["fl_x"], 0, meta["cx"]], [0, meta["fl_y"], meta["cy"]], [0, 0, 1]])
    assert ds.images.shape == (len(meta["frames"]), meta["h"], meta["w"], 3)


def _instant_ngp_form(src, dst):
    """Rewrite a nerfstudio-form transforms.json as instant-ngp writes it: camera_angle_x, no w/h/cx/cy."""
    meta = json.loads(src.read_text())
    meta["camera_angle_x"] = 2 * np.arctan(meta["w"] / (2 * meta["fl_x"]))
    meta["camera_angle_y"] = 2 * np.arctan(meta["h"] / (2 * meta["fl_y"]))
    for k in ("fl_x", "fl_y", "cx", "cy", "w", "h", "camera_model", "nerfgym"):
        del meta[k]
    meta["aabb_scale"] = 16
    for f in meta["frames"]:
        f["file_path"] = "../aerial/" + f["file_path"][: -len(".png")]  # instant-ngp often omits the suffix
        f["depth_path"] = "../aerial/" + f.pop("depth_file_path")
        del f["semantics_file_path"]  # nerfgym's own field
    meta["integer_depth_scale"] = 0.001
    dst.parent.mkdir(exist_ok=True)
    dst.write_text(json.dumps(meta))
    return dst


@pytest.mark.parametrize("form", ["nerfstudio", "instant-ngp"])
def test_a_known_point_projects_to_its_pixel(tiny_capture, renderer, form):
    """A point the renderer saw at pixel (u, v) projects back to that pixel's centre through the file."""
    path = tiny_capture / "aerial" / "transforms.json"
    if form == "instant-ngp":
        path = _instant_ngp_form(path, tiny_capture / "ingp" / "transforms.json")
    ds = load_transforms(path)
    i, v, u = 3, 17, 9
    cam = ds.camera(i)
    _, depth = renderer.render(ds.c2w[i:i + 1], cam)
    o, d = camera_rays(ds.c2w[i:i + 1], cam)
    point = o[0, v, u] + depth[0, v, u] * d[0, v, u]
    px, z = project(point[None], ds.c2w[i], cam)
    assert np.allclose(px[0], [u + 0.5, v + 0.5], atol=1e-6)
    assert z[0] == pytest.approx(ds.depth[i, v, u], abs=6e-4)  # the 16-bit depth PNG, in mm


def test_depth_png_round_trip(tiny_capture, renderer):
    ds = load_transforms(tiny_capture / "ground")
    _, depth = renderer.render(ds.c2w, ds.camera(0))
    known = np.isfinite(ds.depth)
    assert known.mean() > 0.4  # the sky has no depth
    assert np.array_equal(known, np.isfinite(depth))
    assert np.abs(ds.depth[known] - depth[known]).max() <= 5e-4


def test_pose_noise_keeps_true_poses(tmp_path, tiny_config):
    from dataclasses import replace

    cfg = replace(tiny_config, pose_noise_m=0.02, pose_noise_deg=1.0, ground_images=0)
    capture_town(tmp_path, TownConfig(), cfg, progress=False, export_mesh=False)
    ds = load_transforms(tmp_path / "aerial")
    assert ds.true_c2w is not None
    err = np.linalg.norm(ds.c2w[:, :3, 3] - ds.true_c2w[:, :3, 3], axis=1)
    assert 0.005 < err.mean() < 0.08
    angle = np.degrees(np.arccos(np.clip((np.einsum("nij,nij->n", ds.c2w[:, :3, :3], ds.true_c2w[:, :3, :3]) - 1) / 2,
                                         -1, 1)))
    assert 0.3 < angle.mean() < 4.0


def test_same_seed_same_bytes(tiny_capture, tiny_config, tmp_path):
    capture_town(tmp_path, TownConfig(), tiny_config, progress=False, export_mesh=False)
    files = sorted(p.relative_to(tiny_capture) for p in tiny_capture.rglob("*.png"))
    assert len(files) > 20
    for f in files:
        assert (tiny_capture / f).read_bytes() == (tmp_path / f).read_bytes(), f


def test_other_seed_other_town(tiny_capture, tiny_config, tmp_path):
    capture_town(tmp_path, TownConfig(seed=1), tiny_config, progress=False, export_mesh=False)
    a = read_png(tiny_capture / "aerial" / "images" / "frame_00000.png")
    b = read_png(tmp_path / "aerial" / "images" / "frame_00000.png")
    assert not np.array_equal(a, b)
