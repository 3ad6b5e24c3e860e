"""The volumetric bake: its renderer against the unbaked field, floaters, empty-space skipping, the file, the CLI."""

import json
import shutil

import numpy as np
import pytest

from nerfgym.bake import bake_run, bake_volumetric
from nerfgym.cameras import Camera, look_at
from nerfgym.cli import main
from nerfgym.data.transforms import load_transforms
from nerfgym.errors import ArtifactError
from nerfgym.field.backend import render_image
from nerfgym.field.metrics import psnr
from nerfgym.render.volumetric import VolumetricRenderer
from nerfgym.scene_folder import LEGACY_VOLUMETRIC_FILE, ROADS_FILE, SCENE_FILE, VOLUMETRIC_FILE, VolumetricField


@pytest.fixture(scope="module")
def baked_tiny(tiny_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("scene")
    return out, bake_run(tiny_run[0], out)[0]


def test_volumetric_render_matches_the_unbaked_field(tiny_run, tiny_aerial, baked_tiny):
    _, trainer = tiny_run
    out, _ = baked_tiny
    renderer = VolumetricRenderer(VolumetricField.load(out / VOLUMETRIC_FILE))
    ground = load_transforms(tiny_aerial / "ground")
    cam = ground.camera(0)
    scores = []
    for i in range(len(ground)):
        ref, _, _ = render_image(trainer.field, ground.c2w[i], cam)
        rgb, depth = renderer.render(ground.c2w[i][None], cam)
        assert rgb.shape == (1, cam.height, cam.width, 3) and rgb.dtype == np.uint8 and depth.dtype == np.float32
        scores.append(psnr(rgb[0] / 255.0, ref))
    assert np.mean(scores) >= 30.0, scores  # 40.7 dB measured
    assert (out / ROADS_FILE).exists() and (out / SCENE_FILE).exists()


def _synthetic(box_hi=(2.0, 2.0, 1.0), n=(41, 41, 21)):
    """A ground slab, a grounded pillar and a floating blob, in the voxel field's raw convention."""
    raw = np.full((*n, 4), -10.0, np.float32)
    raw[..., 1:] = 0.0
    raw[:, :, :2, 0] = 6.0  # the ground
    raw[:, :, :2, 1] = 3.0  # reddish
    raw[8:12, 8:12, :15, 0] = 6.0  # a pillar standing on it
    raw[28:31, 28:31, 12:15, 0] = 6.0  # a blob in mid-air
    box = np.array([[0.0, 0.0, 0.0], box_hi])
    step = 0.5 * float(((box[1] - box[0]) / (np.array(n) - 1)).min())
    bg = (np.array([0.3, 0.5, 0.9]), np.array([0.8, 0.8, 0.9]), np.array([0.3, 0.3, 0.3]))
    return raw, box, step, bg


def test_floaters_go_and_grounded_things_stay():
    raw, box, step, bg = _synthetic()
    baked = bake_volumetric(raw, box, step, bg, {})
    dens = baked.grid[..., 0]
    assert dens[29, 29, 13] == 0  # the blob is gone
    assert dens[10, 10, 10] > 200 and dens[20, 20, 0] > 200  # the pillar and the ground are kept
    assert baked.config["bake"]["floater_vertices_removed"] >= 27


def test_empty_space_skipping_does_not_change_the_picture():
    raw, box, step, bg = _synthetic()
    baked = bake_volumetric(raw, box, step, bg, {})
    cam = Camera.from_fov(48, 32, 80)
    poses = np.stack([look_at(np.array([0.3, 0.2, 0.25]), np.array([1.5, 1.5, 0.1])),
                      look_at(np.array([1.8, 0.3, 0.6]), np.array([0.5, 1.0, 0.0]))])
    fast, fast_depth = VolumetricRenderer(baked).render(poses, cam)
    baked.empty[:] = 0
    baked.dense[:] = 0  # every cell dense: one sample per step everywhere
    slow, slow_depth = VolumetricRenderer(baked).render(poses, cam)
    assert psnr(fast / 255.0, slow / 255.0) > 40
    hit = np.isfinite(slow_depth)
    assert hit.mean() > 0.5 and np.array_equal(hit, np.isfinite(fast_depth))
    assert np.abs(fast_depth[hit] - slow_depth[hit]).max() < 0.05


def test_volumetric_file_round_trip_and_corruption(baked_tiny, tmp_path):
    out, baked = baked_tiny
    again = VolumetricField.load(out / VOLUMETRIC_FILE)
    assert np.array_equal(again.grid, baked.grid) and again.config == json.loads(json.dumps(baked.config))
    assert again.config["field"]["resolution"] == 96 and "bake" in again.config
    data = (out / VOLUMETRIC_FILE).read_bytes()
    (tmp_path / VOLUMETRIC_FILE).write_bytes(data[: len(data) // 2])
    with pytest.raises(ArtifactError, match="truncated or corrupt"):
        VolumetricField.load(tmp_path / VOLUMETRIC_FILE)


def test_cli_bake_makes_a_scene_the_env_drives(tiny_run, tmp_path, capsys):
    import gymnasium as gym

    assert main(["bake", str(tiny_run[0]), "--out", str(tmp_path / "scene")]) == 0
    assert "baked" in capsys.readouterr().out
    env = gym.make("NerfCity-v0", scene=str(tmp_path / "scene"))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (64, 64, 3) and obs.std() > 1  # a picture, not a constant
    assert main(["bake", str(tmp_path / "no_run"), "--out", str(tmp_path / "x")]) == 2


def test_a_scene_baked_before_the_rename_still_renders(tmp_path):
    """A scene folder holding ``baked.npz`` (the volumetric bake's earlier name) renders as the shipped one does."""
    import gymnasium as gym

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.envs.scene import default_scene

    legacy = shutil.copytree(default_scene(), tmp_path / "legacy")
    (legacy / VOLUMETRIC_FILE).rename(legacy / LEGACY_VOLUMETRIC_FILE)
    envs = [gym.make("NerfCity-v0", scene=scene, renderer="volumetric") for scene in (None, str(legacy))]
    observations = [[env.reset(seed=0)[0]] + [env.step(np.array([0.3], np.float32))[0] for _ in range(3)]
                    for env in envs]
    assert np.array_equal(np.stack(observations[0]), np.stack(observations[1]))
    assert np.stack(observations[0]).std() > 1  # a picture, not a constant


def test_rebaking_an_old_scene_folder_leaves_one_volumetric_bake(tiny_run, tmp_path):
    """Baking into a folder made before the rename replaces its ``baked.npz`` rather than leaving it beside the new
    ``volumetric.npz``."""
    out = tmp_path / "scene"
    out.mkdir()
    (out / LEGACY_VOLUMETRIC_FILE).write_bytes(b"an older bake")
    bake_run(tiny_run[0], out, surface=None)
    assert (out / VOLUMETRIC_FILE).is_file() and not (out / LEGACY_VOLUMETRIC_FILE).exists()
