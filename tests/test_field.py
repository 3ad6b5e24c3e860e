"""Fitting a field: a tiny real fit, the road prior, checkpoints, resume, determinism."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
from conftest import TINY_FIT

from nerfgym.cameras import Camera, look_at, project
from nerfgym.capture import CaptureConfig, capture_town
from nerfgym.errors import ArtifactError, ConfigError, NerfgymError
from nerfgym.experiments.world import fit_and_bake
from nerfgym.field.backend import CHECKPOINT, read_checkpoint
from nerfgym.field.config import FieldConfig
from nerfgym.field.evaluate import evaluate
from nerfgym.field.rays import estimate_border_colour, road_prior_rays, sample_road_points, street_prior_rays
from nerfgym.field.trainer import Trainer
from nerfgym.field.voxel import VoxelField
from nerfgym.io import write_npz_artifact
from nerfgym.scale import at_scale
from nerfgym.town import Label, TownConfig
from nerfgym.town.drivable import DrivableSurface


def test_tiny_fit_passes_a_psnr_threshold(tiny_run):
    run, trainer = tiny_run
    history = trainer.history
    assert history[-1]["holdout_psnr"] > 16.0  # 17.6 measured
    assert history[-1]["holdout_psnr"] > history[0]["holdout_psnr"]
    train_psnr = np.mean([trainer_psnr for trainer_psnr in _train_psnr(trainer)])
    assert train_psnr > 22.0  # 25.6 measured


def _train_psnr(trainer):
    from nerfgym.field.backend import render_image
    from nerfgym.field.metrics import psnr

    for i in trainer.data.train_idx[:4]:
        rgb, _, _ = render_image(trainer.field, trainer.data.ds.c2w[i], trainer.data.camera)
        yield psnr(rgb, trainer.data.images[i])


def test_metrics_and_pictures(tiny_run, tiny_aerial):
    run, trainer = tiny_run
    metrics = evaluate(run, trainer=trainer, other_aerial=tiny_aerial / "aerial")
    saved = json.loads((run / "metrics.json").read_text())
    # the run's own dataset as the "other" flight: the same held-out views, the same score
    assert metrics["aerial_other"]["views"] == metrics["aerial_holdout"]["views"] > 0
    assert metrics["aerial_other"]["psnr"] == pytest.approx(metrics["aerial_holdout"]["psnr"], abs=1e-6)
    assert saved["format"] == "nerfgym.field_metrics" and saved["config"]["resolution"] == 96
    assert metrics["street"]["views"] == 12
    for key in ("psnr", "ssim", "depth_mae", "road_psnr", "road_depth_mae"):
        assert np.isfinite(metrics["street"][key]), key
    assert (run / "street_side_by_side.png").stat().st_size > 0
    assert (run / "aerial_side_by_side.png").stat().st_size > 0


def test_road_prior_rays_are_normal_and_land_on_the_road(town, renderer):
    rng = np.random.default_rng(0)
    pts = sample_road_points(town.road, 500, rng)
    assert (np.isin(renderer.ground.label_at(pts), [Label.ROAD, Label.MARKING])).all()
    o, d, depth = road_prior_rays(pts, 2.5)
    assert np.allclose(d, [0, 0, -1]) and np.allclose(o[:, 2], 2.5)
    hit = o + depth[:, None] * d
    assert np.allclose(hit[:, 2], 0.0) and np.allclose(hit[:, :2], pts)


def test_street_prior_rays_graze_the_road_and_stay_over_it(town, renderer):
    from nerfgym.town.roads import sample_lane_points

    rng = np.random.default_rng(0)
    pts, heading = sample_lane_points(town.road, 500, rng, lateral_share=1.0)
    lo = np.array(town.bounds[:2])
    drivable = DrivableSurface.for_scale(town.road, 1.0, tuple(lo))
    o, d, depth = street_prior_rays(pts, heading, 0.2, rng, drivable)
    hit = o + depth[:, None] * d
    assert np.allclose(hit[:, 2], 0.0) and np.allclose(hit[:, :2], pts) and np.allclose(o[:, 2], 0.2)
    grazing = np.abs(d[:, 2]) < 0.99
    assert 0.6 < grazing.mean() < 1.0  # in the turns a chord would leave the road: those come straight down
    assert np.allclose(d[~grazing], [0, 0, -1])
    for f in (0.25, 0.5, 0.75):  # the ground track of every grazing ray lies on the road
        track = o[grazing, :2] + f * (pts[grazing] - o[grazing, :2])
        assert np.isin(renderer.ground.label_at(track), [Label.ROAD, Label.MARKING]).mean() > 0.97


def test_checkpoint_carries_config_and_version(tiny_run):
    run, _ = tiny_run
    header, arrays = read_checkpoint(run / CHECKPOINT)
    assert header["format_version"] == 1 and FieldConfig.from_dict(header["config"]) == at_scale(TINY_FIT, 1.0)
    assert arrays["field/grid"].dtype == np.float32


def test_checkpoint_from_before_a_config_field_still_loads(tiny_run, tmp_path):
    run, trainer = tiny_run
    header, arrays = read_checkpoint(run / CHECKPOINT)
    del header["config"]["haze_threshold"]  # added later; older checkpoints lack it
    header["config"]["lr"] = 0.1  # the voxel grid's own, written out before lr=0 meant "the backend's own"
    shutil.copytree(run, tmp_path / "old")
    write_npz_artifact(tmp_path / "old" / CHECKPOINT, header, arrays)
    old = Trainer.from_run(tmp_path / "old")
    assert old.step == trainer.step and old.config.haze_threshold == 0.0
    again = Trainer(trainer.dataset_path, tmp_path / "old", TINY_FIT)  # the same options, lr left at 0
    assert again.resume() and again.step == trainer.step
    other = Trainer(trainer.dataset_path, tmp_path / "old", replace(TINY_FIT, lr=0.05))
    with pytest.raises(ArtifactError, match="another config"):
        other.resume()


def test_clearing_the_air_empties_haze_in_the_grid_and_its_average():
    cfg = replace(TINY_FIT, resolution=32, coarse_stages=0, upsample_steps=(), haze_threshold=2.0)
    field = VoxelField(cfg, np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.5]]), np.zeros(3))
    for grid in (field.grid, field.ema):
        grid[:, :, :2, 0] = 3.0  # a ground surface (25 /m)
        grid[:, :, 2:, 0] = 0.0  # haze over it (1.2 /m)
    assert field.clear_air() == 2 * 32 * 32 * (field.grid.shape[2] - 3)
    assert (field.ema[:, :, 3:, 0] == cfg.initial_density).all() and (field.grid[:, :, :2, 0] == 3.0).all()


def test_solid_interiors_fill_under_roofs_only():
    cfg = replace(TINY_FIT, resolution=32, coarse_stages=0, upsample_steps=(), solid_interiors=0.25)
    field = VoxelField(cfg, np.array([[0.0, 0.0, -0.1], [3.1, 3.1, 0.5]]), np.zeros(3))  # 0.1 m cells, z = 0 at 1
    for grid in (field.grid, field.ema):
        grid[:, :, 1, 0] = 3.0  # the ground (25 /m)
        grid[8:12, 8:12, 4, 0] = 6.0  # a roof 0.3 m up (75 /m), hollow under it
        grid[20, 20, 2, 0] = 6.0  # a kerb 0.1 m up: under solid_interiors, left alone
        grid[25:27, 25:27, 4, 0] = 6.0  # a floater 0.3 m up, 0.04 m^2: under roof_min_area, left alone
    assert field.fill_interiors() == 2 * 16 * 3  # 4 x 4 columns (0.16 m^2), vertices 1..3, grid and average
    assert (field.ema[8:12, 8:12, 1:5, 0] == 6.0).all() and (field.grid[8:12, 8:12, 0, 0] == cfg.initial_density).all()
    assert field.grid[20, 20, 1, 0] == 3.0 and (field.grid[0, 0, 2:, 0] == cfg.initial_density).all()
    assert (field.grid[25:27, 25:27, 2:4, 0] == cfg.initial_density).all()


def test_border_colour_is_the_ground_where_the_box_ends():
    """A nadir view of a 10 m box: grass within 0.5 m of its sides, road inside; the background below the
    horizon takes the grass's colour, not the picture's median (the road's)."""
    box = np.array([[0.0, 0.0, -0.05], [10.0, 10.0, 1.0]])
    camera = Camera(fx=100.0, fy=100.0, cx=100.0, cy=100.0, width=200, height=200)
    c2w = look_at(np.array([5.0, 5.0, 8.0]), np.array([5.0, 5.0, 0.0]), up=np.array([0.0, 1.0, 0.0]))
    u, v = np.meshgrid(np.arange(200) + 0.5, np.arange(200) + 0.5)
    xy = 5.0 + (np.stack([u, -v], -1) - [100, -100]) / 100 * 8.0  # where each pixel meets z = 0
    grass = (np.minimum(xy, 10.0 - xy) < 0.5).any(-1) & ((xy >= 0) & (xy <= 10)).all(-1)
    image = np.where(grass[..., None], [60, 120, 40], [80, 80, 80]).astype(np.uint8)[None]
    px, _ = project(np.array([[0.2, 5.0, 0.0]]), c2w, camera)  # the pixel grid and project() agree
    assert grass[int(px[0, 1]), int(px[0, 0])]
    colour = estimate_border_colour(box, 0.05, image, c2w[None], camera, np.random.default_rng(0))
    assert np.allclose(colour * 255, [60, 120, 40]) and np.median(image.reshape(-1, 3), 0).tolist() == [80, 80, 80]
    away = look_at(np.array([5.0, 5.0, 8.0]), np.array([5.0, 5.0, 20.0]), up=np.array([0.0, 1.0, 0.0]))
    assert estimate_border_colour(box, 0.05, image, away[None], camera, np.random.default_rng(0)) is None


def test_corrupt_checkpoint_is_a_clear_error(tiny_run, tmp_path):
    run, _ = tiny_run
    data = (run / CHECKPOINT).read_bytes()
    (tmp_path / CHECKPOINT).write_bytes(data[: len(data) // 3])
    with pytest.raises(ArtifactError, match="truncated or corrupt"):
        read_checkpoint(tmp_path / CHECKPOINT)
    (tmp_path / CHECKPOINT).write_bytes(b"\0" * 100)
    with pytest.raises(ArtifactError, match="truncated or corrupt"):
        read_checkpoint(tmp_path / CHECKPOINT)


def test_same_seed_same_field(tiny_aerial, tmp_path):
    cfg = FieldConfig(backend="voxel", max_steps=40, batch_rays=512, resolution=48, coarse_stages=1,
                      upsample_steps=(20,), eval_every=40)
    grids = []
    for k in range(2):
        tr = Trainer(tiny_aerial / "aerial", tmp_path / str(k), cfg)
        tr.run(progress=False)
        grids.append(tr.field.grid.copy())
    assert np.array_equal(grids[0], grids[1])


@pytest.mark.slow
def test_killed_fit_resumes_and_finishes(tiny_aerial, tmp_path):
    """SIGKILL a `nerfgym fit` after its first checkpoint, rerun the same command, and it finishes."""
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "nerfgym", "fit", str(tiny_aerial / "aerial"), "--out", str(run), "--quiet",
           "--backend", "voxel", "--max-steps", "600", "--batch-rays", "1024", "--resolution", "64",
           "--coarse-stages", "1", "--upsample-steps", "50", "--eval-every", "100",
           "--checkpoint-minutes", "0.02"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while not (run / CHECKPOINT).exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(1.0)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    step_at_kill = read_checkpoint(run / CHECKPOINT)[0]["step"]
    assert 0 < step_at_kill < 600
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert f"resuming {run} at step" in done.stdout
    header, _ = read_checkpoint(run / CHECKPOINT)
    assert header["step"] == 600
    assert (run / "metrics.json").exists()


@pytest.fixture(scope="module")
def default_capture(tmp_path_factory):
    """The default town's default aerial capture (100 views at 256x192) and 50 street views."""
    out = tmp_path_factory.mktemp("default_town")
    capture_town(out, TownConfig(), CaptureConfig(ground_images=50), progress=False, export_mesh=False)
    return out


# measured with MEDIUM_FIT on 2026-12-13: with the prior street PSNR 18.7 dB, road PSNR 23.7 dB (23.1
# without) and road depth MAE 0.16 m (0.34 without)
MEDIUM_STREET_PSNR, MEDIUM_ROAD_DEPTH_MAE = 18.7, 0.16
MEDIUM_FIT = FieldConfig(backend="voxel", max_steps=1200, resolution=256, upsample_steps=(150, 450),
                         eval_every=1200, checkpoint_minutes=1e9)


@pytest.mark.slow
def test_road_prior_improves_street_views(default_capture, tmp_path):
    """Street-level quality with and without the road prior (about 5 minutes).

    At this budget and above the prior helps; on much smaller fits (a 192-vertex grid, 128x96
    images, 700 steps) it was measured to hurt (benchmarks/RESULTS.md, the field stage).
    """
    street = {}
    for prior in (True, False):
        tr = Trainer(default_capture / "aerial", tmp_path / str(prior), replace(MEDIUM_FIT, road_prior=prior))
        tr.run(progress=False, save=False)
        street[prior] = evaluate(tmp_path / str(prior), trainer=tr)["street"]
    with_prior, without = street[True], street[False]
    assert with_prior["road_psnr"] > without["road_psnr"]
    assert with_prior["road_depth_mae"] < without["road_depth_mae"]
    assert with_prior["psnr"] > MEDIUM_STREET_PSNR - 1.0
    assert with_prior["road_depth_mae"] < MEDIUM_ROAD_DEPTH_MAE + 0.05


@pytest.mark.slow
def test_pose_refinement_moves_noisy_poses_toward_the_truth(tmp_path):
    """2 cm / 1 deg of pose noise, a 256-vertex fit of 1200 steps with refinement (about 4 minutes).

    Measured on 2026-12-13 at this budget: rotation error 1.71 -> 0.70 deg, position error after the
    rigid alignment 3.16 -> 2.13 cm (at the full default budget: 0.51 deg and 1.41 cm). With the flight over
    the outer houses (2026-12-15; its outer rows see more grass past the town, which pins a pose less):
    position 3.16 -> 2.47 cm.
    """
    from nerfgym.field.evaluate import pose_errors

    town = tmp_path / "town"
    capture_town(town, TownConfig(), CaptureConfig(ground_images=4, pose_noise_m=0.02, pose_noise_deg=1.0),
                 progress=False, export_mesh=False)
    tr = Trainer(town / "aerial", tmp_path / "run", replace(MEDIUM_FIT, pose_refine=True))
    tr.run(progress=False, save=False)
    before = pose_errors(tr.data.ds.c2w[tr.data.train_idx], tr.data.ds.true_c2w[tr.data.train_idx])
    after = pose_errors(tr.current_poses()[tr.data.train_idx], tr.data.ds.true_c2w[tr.data.train_idx])
    assert after["rotation_deg"] < before["rotation_deg"] / 2
    assert after["aligned_position_m"] < before["aligned_position_m"] / 1.15


BOX = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.2]])


def _batch(n=64, seed=0):
    """Rays straight down onto the box from 0.5 m: origins, dirs, jitter, target rgb, depth, weights."""
    rng = np.random.default_rng(seed)
    origins = np.column_stack([rng.uniform(0, 1, (n, 2)), np.full(n, 0.5)])
    dirs = np.tile([0.0, 0.0, -1.0], (n, 1))
    return origins, dirs, rng.uniform(0, 1, n), rng.uniform(0, 1, (n, 3)), np.zeros(n), np.ones(n), np.zeros(n)


@pytest.mark.parametrize("option", [{"tv_density": 1e-4}, {"tv_colour": 0.0}, {"haze_threshold": 2.0},
                                    {"coarse_stages": 1, "upsample_steps": (100,)}, {"initial_density": -5.0},
                                    {"threads": 4}])
def test_hashgrid_refuses_the_voxel_grids_own_options(option):
    from nerfgym.field.backend import make_backend

    name, value = next(iter(option.items()))
    with pytest.raises(ConfigError, match=rf"FieldConfig\.{name} = {re.escape(repr(value))} applies to the voxel "
                                          rf"backend only; the hashgrid backend expects the default"):
        make_backend(FieldConfig(backend="hashgrid", **option), BOX, np.zeros(3))


def test_voxel_lr_is_the_first_adam_step_and_defaults_to_its_own():
    old = FieldConfig.from_dict({**FieldConfig().to_dict(), "lr": 0.1})  # as checkpoints before lr=0 meant "own"
    cfg = replace(old, backend="voxel", resolution=32, coarse_stages=0, upsample_steps=())
    for lr, expected in ((0.1, 0.1), (0.0, 0.1), (0.03, 0.03)):
        field = VoxelField(replace(cfg, lr=lr), BOX, np.zeros(3))
        before = field.grid.copy()
        field.train_step(*_batch(), 0.5, False)
        assert np.isclose(np.abs(field.grid - before).max(), 0.5 * expected, rtol=1e-3)  # Adam's first step: lr


def test_hashgrid_honours_lr_sparsity_and_occupancy_warmup():
    from nerfgym.field.hashgrid import HashGridField

    assert HashGridField(FieldConfig(backend="hashgrid"), BOX, np.zeros(3)).opt.param_groups[0]["lr"] == 1e-2
    field = HashGridField(FieldConfig(backend="hashgrid", lr=3e-3, sparsity=0.1, occupancy_every=1,
                                      occupancy_warmup=2), BOX, np.zeros(3))
    tables = field.model.encoding.tables.detach().clone()
    batch = _batch()
    rgb, loss, _, _ = field.train_step(*batch, 0.5, False)
    assert field.opt.param_groups[0]["lr"] == 1.5e-3
    step = (field.model.encoding.tables.detach() - tables).abs().max().item()
    assert np.isclose(step, 1.5e-3, rtol=1e-3)  # Adam's first step: lr
    prior = loss - ((rgb - batch[3]) ** 2).mean(1)  # w_rgb 1, w_depth 0: the rest is the sparsity prior
    assert (prior > 0.1 * 48 * np.log1p(2 * 0.3**2)).all()  # 48 samples of a fresh field's ~0.37 /m at least
    assert (field.occ_density == 1e3).all()  # no occupancy update before occupancy_warmup
    field.train_step(*_batch(seed=1), 1.0, False)
    assert (field.occ_density < 1e3).any()


def test_a_profiled_fit_times_every_part_per_stage_and_fits_the_same_field(tiny_aerial, tmp_path):
    from nerfgym.field.profile import StepProfile

    config = replace(TINY_FIT, max_steps=64)
    plain, profiled = (Trainer(tiny_aerial / "aerial", tmp_path / name, config) for name in ("plain", "profiled"))
    profiled.profile = prof = StepProfile()
    for tr in (plain, profiled):
        tr.run(progress=False, save=False)
    assert np.array_equal(plain.field.grid, profiled.field.grid)  # timing changes nothing
    assert len(prof.steps) == 2 and list(prof.steps.values()) == [60, 4], dict(prof.steps)  # upsampled at step 60
    for stage in prof.steps:
        for part in ("sampling", "kernel", "optimiser", "upkeep", "step"):
            assert prof.seconds[stage][part] > 0, (stage, part)
        inner = sum(prof.seconds[stage][p] for p in ("kernel", "gather", "optimiser", "upkeep"))
        assert inner <= prof.seconds[stage]["step"]
    assert sum(prof.calls[s]["evaluation"] for s in prof.steps) == 1  # at step 64, the last


def test_a_fit_spends_at_most_a_fiftieth_of_its_time_on_checkpoints(tiny_aerial, tmp_path):
    """With checkpoint_minutes 0 a checkpoint would follow every step; each waits 50 times the last one's writing."""

    class Timed(Trainer):
        saves: list[tuple[float, float]] = []  # (begun, ended)

        def save(self) -> None:
            begun = time.perf_counter()
            super().save()
            self.saves.append((begun, time.perf_counter()))

    tr = Timed(tiny_aerial / "aerial", tmp_path / "run", replace(TINY_FIT, max_steps=120, checkpoint_minutes=0.0))
    tr.run(progress=False)
    saves = tr.saves[:-1]  # the last is the end's, always written
    assert 2 <= len(saves) < 60, len(saves)
    for (b0, e0), (b1, _) in zip(saves, saves[1:], strict=False):
        assert b1 - e0 >= 50 * (e0 - b0)


def test_the_road_prior_waits_for_its_warmup(tiny_aerial, tmp_path):
    tr = Trainer(tiny_aerial / "aerial", tmp_path / "run", replace(TINY_FIT, road_prior_warmup=60))
    assert tr.data.road is not None and tr.data.road_colour is not None
    assert len(tr.batch()[1]) == TINY_FIT.batch_rays  # image rays only
    tr.step = 60
    assert len(tr.batch()[1]) == TINY_FIT.batch_rays + int(TINY_FIT.batch_rays * TINY_FIT.road_prior_fraction)
    with pytest.raises(ConfigError, match="road_prior_warmup must be >= 0"):
        replace(TINY_FIT, road_prior_warmup=-1)


def test_the_budget_is_steps_and_the_clock_only_a_safety_limit_that_says_when_it_fires(tiny_aerial, tmp_path):
    assert FieldConfig().max_minutes >= 2 * 10  # far past the default fit's steps on 2 cores (about 9 min)
    done = Trainer(tiny_aerial / "aerial", tmp_path / "steps", replace(TINY_FIT, max_steps=20))
    done.run(progress=False, save=False)
    assert done.step == 20 and not done.stopped_by_clock
    config = replace(TINY_FIT, max_steps=10**6, max_minutes=1e-3)
    clocked = Trainer(tiny_aerial / "aerial", tmp_path / "clock", config)
    with pytest.warns(UserWarning, match="stopped by FieldConfig.max_minutes .* at step"):
        clocked.run(progress=False)
    assert 0 < clocked.step < 10**6 and clocked.stopped_by_clock
    resumed = Trainer(tiny_aerial / "aerial", tmp_path / "clock", config)
    assert resumed.resume() and resumed.step == clocked.step and resumed.stopped_by_clock  # the checkpoint says so
    with pytest.warns(UserWarning, match="stopped by FieldConfig.max_minutes"):
        resumed.run(progress=False, save=False)
    assert resumed.step > clocked.step  # the clock counts each run, so a stopped fit goes on where it was
    # nerfgym reproduce caches no field the clock cut short (it would depend on the machine): it says how to resume
    with pytest.warns(UserWarning), pytest.raises(NerfgymError, match="rerun the same command to resume"):
        fit_and_bake(tiny_aerial / "aerial", tmp_path / "stage", tmp_path / "scene", config, 0)
    assert not (tmp_path / "scene").exists()


def test_a_fit_without_a_road_network_runs_without_the_prior_and_says_so(tiny_aerial, tmp_path, capsys):
    from nerfgym.cli import main

    ds = tmp_path / "aerial"
    shutil.copytree(tiny_aerial / "aerial", ds)
    (ds / "road_network.json").unlink()
    assert main(["fit", str(ds), "--out", str(tmp_path / "run"), "--quiet", "--max-steps", "20", "--resolution", "32",
                 "--coarse-stages", "1", "--upsample-steps", "10", "--batch-rays", "256"]) == 0
    out = capsys.readouterr().out
    assert "no road network at" in out and "fitting without the road prior" in out and "held-out aerial PSNR" in out
    assert Trainer.from_run(tmp_path / "run").config.road_prior is False  # the checkpoint says so too
    with pytest.raises(ArtifactError, match="missing.json: file not found"):  # asked for and absent: an error
        Trainer(ds, tmp_path / "other", TINY_FIT, roads=tmp_path / "missing.json")
    # a scene needs roads: the bake asks for them, and takes a map drawn after the fit
    assert main(["bake", str(tmp_path / "run"), "--out", str(tmp_path / "scene")]) == 2
    assert "has no road network" in capsys.readouterr().err and not (tmp_path / "scene").exists()
    roads = tiny_aerial / "aerial" / "road_network.json"
    assert main(["bake", str(tmp_path / "run"), "--out", str(tmp_path / "scene"), "--roads", str(roads)]) == 0
    assert (tmp_path / "scene" / "road_network.json").read_text() == roads.read_text()


def test_the_points_prior_casts_rays_from_a_training_view_that_saw_each_point(tiny_aerial, tmp_path):
    """nerfgym poses' points3d.npz beside a dataset: each prior ray starts at a training camera that saw the point
    and ends on it (its target depth); a point only a held-out view saw is never used."""
    from nerfgym.data.points import POINTS_FILE, write_points

    ds = tmp_path / "aerial"
    shutil.copytree(tiny_aerial / "aerial", ds)
    xyz = np.array([[1.0, 1.0, 0.0], [2.0, 3.0, 0.1], [0.5, 2.0, 0.0]])
    rgb = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], np.uint8)
    held = 4  # TINY_FIT holds out every 8th frame from the 5th: frame 4
    write_points(ds / POINTS_FILE, xyz, rgb, [np.array([0, 2]), np.array([held]), np.array([1, held])], {})
    tr = Trainer(ds, tmp_path / "run", TINY_FIT)
    assert held in tr.data.held_idx and set(tr.data.points.frame) == {0, 1, 2} and 1 not in tr.data.points.point
    img, o, d, _, colour, depth, w_rgb, w_depth = tr.batch()
    n = int(TINY_FIT.batch_rays * TINY_FIT.points_prior_fraction)
    road = len(o) - len(img) - n  # the road prior's rays come between
    po, pd, pc, pz = o[-n:], d[-n:], colour[-n:], depth[-n:]
    hit = po + pz[:, None] * pd
    which = np.argmin(np.linalg.norm(hit[:, None] - xyz[None], axis=-1), axis=1)
    assert road > 0 and np.allclose(hit, xyz[which], atol=1e-9) and np.allclose(np.linalg.norm(pd, axis=1), 1.0)
    assert np.allclose(pc, rgb[which] / 255.0) and (w_depth[-n:] > 0).all() and (w_rgb[-n:] == 0.3).all()
    centres = tr.data.ds.c2w[:, :3, 3]
    assert all(np.linalg.norm(centres[[0, 1, 2]] - p, axis=1).min() < 1e-9 for p in po)


def test_seen_by_says_which_points_a_training_view_sees():
    from nerfgym.field.evaluate import seen_by

    camera = Camera.from_fov(64, 48, 60.0)
    above = look_at(np.array([0.0, 0.0, 10.0]), np.array([0.0, 1e-3, 0.0]))
    # below it, to one side, far off, behind it
    points = np.array([[0.0, 0.0, 0.0], [3.0, 2.0, 0.0], [40.0, 0.0, 0.0], [0.0, 0.0, 20.0]])
    assert seen_by(points, above[None], camera).tolist() == [True, True, False, False]
    aside = look_at(np.array([40.0, 0.0, 10.0]), np.array([40.0, 1e-3, 0.0]))
    assert seen_by(points[None], np.stack([above, aside]), camera).tolist() == [[True, True, True, False]]
