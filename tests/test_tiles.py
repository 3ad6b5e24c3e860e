"""A town fitted as tiles (nerfgym.field.tiles): the layout, what each tile trains on, the stitch, and Ray."""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import TINY_FIT

from nerfgym.errors import ArtifactError, ConfigError
from nerfgym.field.backend import CHECKPOINT, read_checkpoint
from nerfgym.field.evaluate import evaluate
from nerfgym.field.run import load_field
from nerfgym.field.tiled_fit import fit_tiles
from nerfgym.field.tiles import TileRegion, ground_points, layout
from nerfgym.field.trainer import Trainer
from nerfgym.grid import grid_shape


def lattice(box, shape):
    """The vertex coordinates along x and y of a grid of ``shape`` over ``box``."""
    return [np.linspace(box[0, a], box[1, a], shape[a]) for a in (0, 1)]


@pytest.mark.parametrize("n", [2, 4, 6])
def test_layout_cuts_the_grid_on_its_vertex_lattice(n):
    box = np.array([[-2.65, -2.65, -0.05], [18.65, 12.3, 1.07]])
    shape = grid_shape(box, 300)
    tiles = layout(box, 300, n, overlap=1.0)
    assert len(tiles) == n
    owner = np.zeros(shape[:2], int)
    full = lattice(box, shape)
    for t in tiles:
        i0, i1, j0, j1 = t["core"]
        f0, f1, g0, g1 = t["fit"]
        owner[i0:i1, j0:j1] += 1
        assert f0 <= i0 < i1 <= f1 and g0 <= j0 < j1 <= g1
        region = TileRegion.from_dict(t["region"])
        tile_shape = grid_shape(region.box, t["resolution"])
        assert tile_shape == (f1 - f0, g1 - g0, shape[2])  # its finest grid is the whole grid's, cut
        own = lattice(region.box, tile_shape)
        np.testing.assert_allclose(own[0], full[0][f0:f1], atol=1e-9)
        np.testing.assert_allclose(own[1], full[1][g0:g1], atol=1e-9)
        np.testing.assert_allclose(region.core, [[full[0][i0], full[1][j0]], [full[0][i1 - 1], full[1][j1 - 1]]])
        # the overlap: a metre (or the box's edge) on every side
        assert (full[0][i0] - full[0][f0] >= 1.0 - 1e-9) or f0 == 0
        assert (full[1][g1 - 1] - full[1][j1 - 1] >= 1.0 - 1e-9) or g1 == shape[1]
    assert (owner == 1).all()  # every vertex of the whole grid comes from exactly one core


def test_layout_refuses_more_tiles_than_the_grid_holds():
    with pytest.raises(ConfigError, match="fewer than 2 vertices"):
        layout(np.array([[0, 0, 0], [1, 1, 0.1]], float), 16, 64, overlap=0.1)


def test_a_tile_trains_on_the_rays_and_views_that_see_it(tiny_aerial):
    from nerfgym.data.transforms import load_transforms

    ds = load_transforms(tiny_aerial / "aerial")
    box = np.array(ds.metadata["scene_box"], float)
    region = TileRegion(np.array([[box[0, 0], box[0, 1], -0.05], [3.0, box[1, 1], box[1, 2]]]),
                        np.array([[box[0, 0], box[0, 1]], [2.0, box[1, 1]]]))
    tr = Trainer(tiny_aerial / "aerial", "unused", TINY_FIT, tile=region)
    assert len(tr.data.ds) < len(ds)  # views that see none of it are left out
    n_pix = tr.data.camera.width * tr.data.camera.height
    for pool, core in zip(tr.data.tile_rays, (False, True), strict=True):
        img, pix = np.divmod(pool, n_pix)
        for i in np.unique(img):
            xy, down = ground_points(tr.data.ds.c2w[i], tr.data.dirs_cam)
            mine = pix[img == i]
            assert down[mine].all() and region.inside(xy[mine], core=core).all()
            assert region.inside(xy[down], core=core).sum() == len(mine)  # and all of them
    assert set(np.unique(tr.data.tile_rays[0] // n_pix)) <= set(tr.data.train_idx)
    assert set(np.unique(tr.data.tile_rays[1] // n_pix)) <= set(tr.data.held_idx)
    tr.step = tr.config.road_prior_warmup
    _, o, d, _, _, depth, w_rgb, w_depth = tr.batch()
    prior = w_depth > 0
    assert prior.any() and region.inside((o + depth[:, None] * d)[prior, :2]).all()  # the road prior's too


@pytest.fixture(scope="module")
def tiled(tiny_aerial, tmp_path_factory):
    out = tmp_path_factory.mktemp("tiled")
    spec = fit_tiles(tiny_aerial / "aerial", out, TINY_FIT, 2, progress=False)
    return out, spec


def test_tiles_stitch_into_one_field_as_good_as_one_fit(tiled, tiny_run):
    out, spec = tiled
    assert [t["steps"] for t in spec["tiles"]] == [t["config"]["max_steps"] for t in spec["tiles"]]
    assert sum(t["share"] for t in spec["tiles"]) > 1.0  # the overlap is fitted twice
    fitted = load_field(out)
    inner = fitted.field.backend
    assert inner.grid.shape == tiny_run[1].field.backend.grid.shape
    for t in spec["tiles"]:  # each core is its tile's, as it fitted it
        tile = load_field(out / t["run"]).field.backend
        (i0, i1, j0, j1), (f0, _, g0, _) = t["core"], t["fit"]
        np.testing.assert_array_equal(inner.ema[i0:i1, j0:j1], tile.ema[i0 - f0:i1 - f0, j0 - g0:j1 - g0])
        np.testing.assert_array_equal(inner.grid[i0:i1, j0:j1], tile.grid[i0 - f0:i1 - f0, j0 - g0:j1 - g0])
        assert inner.m is None  # loaded to render: no Adam moments read
    one = evaluate(tiny_run[0], trainer=tiny_run[1])
    both = evaluate(out)  # nerfgym eval reads a tiled folder as one run
    assert both["steps"] == sum(t["steps"] for t in spec["tiles"])
    # measured: aerial 17.8 against 18.3 dB, street 15.8 against 13.9 (each tile takes its share of 160 steps)
    assert both["aerial_holdout"]["psnr"] > one["aerial_holdout"]["psnr"] - 1.5
    assert both["street"]["psnr"] > one["street"]["psnr"] - 1.5


def test_tiles_bake_into_a_scene_the_env_drives(tiled, tmp_path):
    import gymnasium as gym

    from nerfgym.bake import bake_run

    out, _ = tiled
    bake_run(out, tmp_path / "scene")
    env = gym.make("NerfCity-v0", scene=str(tmp_path / "scene"))
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    assert np.isfinite(obs).all() and obs.std() > 0


def test_a_tiled_fit_resumes_and_refuses_other_options(tiled, tiny_aerial):
    out, spec = tiled
    before = read_checkpoint(out / "tile_0" / CHECKPOINT, arrays=False)[0]["elapsed"]
    again = fit_tiles(tiny_aerial / "aerial", out, TINY_FIT, 2, progress=False)  # finished: nothing to fit
    assert read_checkpoint(out / "tile_0" / CHECKPOINT, arrays=False)[0]["elapsed"] == before
    assert [t["steps"] for t in again["tiles"]] == [t["steps"] for t in spec["tiles"]]
    with pytest.raises(ArtifactError, match="another config, seed or layout"):
        fit_tiles(tiny_aerial / "aerial", out, TINY_FIT, 2, seed=1, progress=False)
    with pytest.raises(ArtifactError, match="another config, seed or layout"):
        fit_tiles(tiny_aerial / "aerial", out, TINY_FIT, 2, overlap=0.5, progress=False)


def test_tiles_refuse_the_hash_grid_and_a_missing_ray(tiny_aerial, tmp_path):
    with pytest.raises(ConfigError, match="voxel backend"):
        fit_tiles(tiny_aerial / "aerial", tmp_path, replace(TINY_FIT, backend="hashgrid"), 2, progress=False)
    with pytest.raises(ConfigError, match="executor must be one of"):
        fit_tiles(tiny_aerial / "aerial", tmp_path, TINY_FIT, 2, executor="dask", progress=False)
    if importlib.util.find_spec("ray") is None:  # the default venv: said before any work
        with pytest.raises(ConfigError, match=r"--executor ray needs Ray: pip install 'nerfgym\[rllib\]'"):
            fit_tiles(tiny_aerial / "aerial", tmp_path, TINY_FIT, 2, executor="ray", progress=False)
        assert not (tmp_path / "tiles.json").exists()


def test_an_unfinished_tile_is_named(tiled, tmp_path):
    import shutil

    out, _ = tiled
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    shutil.rmtree(copy / "tile_1")
    with pytest.raises(ArtifactError, match="tile_1: tile 1 has no checkpoint"):
        load_field(copy)


@pytest.mark.slow
def test_ray_tiles_are_the_sequential_tiles_byte_for_byte(tiled, tiny_aerial, tmp_path):
    """Two tiles as Ray tasks on a local two-worker cluster: the same checkpoints' fields as one after another."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning")
    try:
        spec = fit_tiles(tiny_aerial / "aerial", tmp_path, TINY_FIT, 2, executor="ray", progress=False)
    finally:
        ray.shutdown()
    out, _ = tiled
    for t in spec["tiles"]:
        _, a = read_checkpoint(out / t["run"] / CHECKPOINT)
        _, b = read_checkpoint(tmp_path / t["run"] / CHECKPOINT)
        assert a.keys() == b.keys()
        for k in a:
            assert a[k].tobytes() == b[k].tobytes(), k
    assert load_field(out).field.backend.ema.tobytes() == load_field(tmp_path).field.backend.ema.tobytes()


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
def test_a_killed_ray_fit_leaves_no_worker(tiny_aerial, tmp_path):
    """``nerfgym fit --tiles 2 --executor ray`` killed while its tasks run: Ray's processes end with it (its tasks
    and its raylet at once; measured: its dashboard and runtime-env agents, which check the raylet, within a
    minute)."""
    pytest.importorskip("ray")
    pytest.importorskip("psutil")
    from test_workers import kill_and_check

    kill_and_check([sys.executable, "-m", "nerfgym", "fit", str(tiny_aerial / "aerial"), "--out", str(tmp_path),
                    "--tiles", "2", "--executor", "ray", "--quiet", "--max-steps", "4000", "--resolution", "96",
                    "--coarse-stages", "1", "--upsample-steps", "60", "--batch-rays", "1024"],
                   workers=2, wait=120, match="ray::fit_tile", grace=90)


def test_nerfgym_fit_tiles_then_bake(tiny_aerial, tmp_path, capsys):
    from nerfgym.cli import main

    run = tmp_path / "run"
    main(["fit", str(tiny_aerial / "aerial"), "--out", str(run), "--tiles", "2", "--tile-overlap", "0.8", "--quiet",
          "--max-steps", "40", "--resolution", "48", "--coarse-stages", "1", "--upsample-steps", "10",
          "--batch-rays", "512"])
    out = capsys.readouterr().out
    assert "fitted 2 tiles (0.80 m overlap) and stitched them" in out and "held-out aerial PSNR" in out
    main(["bake", str(run), "--out", str(tmp_path / "scene")])
    assert (tmp_path / "scene" / "surface.npz").exists()
    with pytest.raises(SystemExit):
        main(["fit", str(tiny_aerial / "aerial"), "--out", str(run), "--tiles", "0"])


def test_a_tile_keeps_the_prior_points_it_sees_renumbered():
    from nerfgym.data.points import SeenPoints

    xyz = np.array([[0.5, 0.5, 0.1], [5.0, 5.0, 0.1], [0.2, 0.8, 0.0]])
    points = SeenPoints(xyz, np.zeros((3, 3)), point=np.array([0, 0, 1, 2, 2]), frame=np.array([1, 4, 4, 2, 4]))
    inside = TileRegion(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]), np.array([[0.0, 0.0], [1.0, 1.0]])).inside
    kept = points.within(np.array([1, 4]), inside)  # views 1 and 4 see the tile; point 1 lies outside it
    assert kept.point.tolist() == [0, 0, 2] and kept.frame.tolist() == [0, 1, 1]
    assert points.within(np.array([2]), lambda xy: xy[:, 0] > 9) is None
