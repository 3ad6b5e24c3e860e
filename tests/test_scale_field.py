"""The field and the bake at any scale: a capture made 10 times larger (every pose, the scene box and the roads times
10, the same pictures) fits the same field with the same seed and bakes to the same street views, 10 times as far
away; every length, area and density per metre of their configs follows the scene's scale."""

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from nerfgym.bake import SurfaceBakeConfig, bake_run
from nerfgym.data.transforms import load_transforms
from nerfgym.field.backend import CHECKPOINT, read_checkpoint
from nerfgym.field.config import FieldConfig
from nerfgym.field.metrics import psnr
from nerfgym.field.scene import scene_scale
from nerfgym.field.trainer import Trainer
from nerfgym.render.surface import SurfaceRenderer
from nerfgym.render.volumetric import VolumetricRenderer
from nerfgym.scale import at_scale, scale_defaults
from nerfgym.scene_folder import ROADS_FILE, SURFACE_FILE, VOLUMETRIC_FILE, SurfaceField, VolumetricField

# how each option scales: a length by the scale, an area by its square, a density per metre by its inverse, a depth
# weight per m^2 by its inverse square; written out so that an option that stops following the scale is caught
FIELD_POWERS = {"road_height": 1, "road_prior_street_height": 1, "solid_interiors": 1, "pose_lr_translation": 1,
                "roof_min_area": 2, "occupancy_threshold": -1, "haze_threshold": -1, "road_prior_depth_weight": -2,
                "points_prior_depth_weight": -2}
BAKE_POWERS = {"fill_height": 1, "ground_tolerance": 1, "carve_margin": 1, "roof_min_area": 2, "threshold": -1}
LANE_LENGTHS = ("start", "end", "width", "center", "radius")  # the lengths of highway-env's lanes' configs
# a tiny fit with every length of the fit at work: both kinds of road-prior rays, pose refinement
FIT = FieldConfig(backend="voxel", max_steps=60, batch_rays=512, resolution=64, coarse_stages=1, upsample_steps=(30,),
                  eval_every=60, holdout_every=8, road_prior_street=0.5, pose_refine=True, pose_warmup=20)
BAKE = SurfaceBakeConfig(street_views=40, street_size=32, carve=1)


def scaled_copy(src, dst, k: float, town_scale: bool = True):
    """A copy of a ``nerfgym town`` output folder ``k`` times larger: its cameras, scene boxes and roads; the
    town config says the scale (or, without ``town_scale``, is gone, and the roads' lane width tells it)."""
    shutil.copytree(src, dst)
    for kind in ("aerial", "ground"):
        path = dst / kind / "transforms.json"
        data = json.loads(path.read_text())
        for frame in data["frames"]:
            pose = np.array(frame["transform_matrix"])
            pose[:3, 3] *= k
            frame["transform_matrix"] = pose.tolist()
        meta = data["nerfgym"]
        meta["scene_box"] = (np.array(meta["scene_box"]) * k).tolist()
        if town_scale:
            meta["config"]["town"]["scale"] = k
        else:
            del meta["config"]["town"]
        path.write_text(json.dumps(data))
        roads = json.loads((dst / kind / ROADS_FILE).read_text())
        for lanes in (lane for out in roads["graph"].values() for lane in out.values()):
            for lane in lanes:
                lane["config"].update({key: (np.asarray(lane["config"][key]) * k).tolist()
                                       for key in LANE_LENGTHS if key in lane["config"]})
        (dst / kind / ROADS_FILE).write_text(json.dumps(roads))
    return dst


@pytest.fixture(scope="module")
def fits(tiny_aerial, tmp_path_factory):
    """The tiny capture and its copy 10 times larger, each fitted with seed 0 and baked: {scale: (trainer, scene)}."""
    root = tmp_path_factory.mktemp("scale_field")
    out = {}
    for k, capture in ((1.0, tiny_aerial), (10.0, scaled_copy(tiny_aerial, root / "x10", 10.0))):
        trainer = Trainer(capture / "aerial", root / f"run{k:g}", FIT, seed=0)
        trainer.run(progress=False)
        bake_run(root / f"run{k:g}", root / f"scene{k:g}", replace(BAKE, car=f"racecar@{k:g}"))
        out[k] = trainer, root / f"scene{k:g}"
    return out


def test_every_length_of_the_fit_and_the_bake_follows_the_scale():
    for cls, powers in ((FieldConfig, FIELD_POWERS), (SurfaceBakeConfig, BAKE_POWERS)):
        assert set(scale_defaults(cls)) == set(powers), cls.__name__  # a new length is listed here too
        one, ten = at_scale(cls(), 1.0), at_scale(cls(), 10.0)
        for name, power in powers.items():
            assert getattr(ten, name) == pytest.approx(getattr(one, name) * 10.0**power), name
    assert at_scale(FieldConfig(road_height=3.0), 10.0).road_height == 3.0  # a value given is kept
    assert at_scale(FieldConfig(), 1.0).road_height == 2.5 and at_scale(SurfaceBakeConfig(), 1.0).fill_height == 0.15


def test_the_fit_reads_the_scale_from_the_town_then_the_roads_then_takes_1(tiny_aerial, tmp_path):
    told = scaled_copy(tiny_aerial, tmp_path / "told", 10.0)
    untold = scaled_copy(tiny_aerial, tmp_path / "untold", 10.0, town_scale=False)
    assert scene_scale(load_transforms(tiny_aerial / "aerial"), tiny_aerial / "aerial" / ROADS_FILE) == 1.0
    assert scene_scale(load_transforms(told / "aerial"), tmp_path / "no_roads.json") == 10.0
    ds = load_transforms(untold / "aerial")
    assert scene_scale(ds, untold / "aerial" / ROADS_FILE) == pytest.approx(10.0)  # lanes of 4.5 m
    assert scene_scale(ds, tmp_path / "no_roads.json") == 1.0
    ds.metadata["scale"] = 7.0  # nerfgym poses writes the dataset's own, under the roads'
    assert scene_scale(ds, tmp_path / "no_roads.json") == 7.0
    assert scene_scale(ds, untold / "aerial" / ROADS_FILE) == pytest.approx(10.0)


def test_a_scene_10_times_larger_fits_the_same_field(fits):
    (one, _), (ten, _) = fits[1.0], fits[10.0]
    assert (one.scale, ten.scale) == (1.0, 10.0)
    psnr1, psnr10 = one.history[-1]["holdout_psnr"], ten.history[-1]["holdout_psnr"]
    assert abs(psnr1 - psnr10) < 0.3 and psnr1 > 14.0, (psnr1, psnr10)
    assert np.abs(one.field.grid - ten.field.grid).mean() < 1e-3  # the same raw grid (identical, as measured)
    header, _ = read_checkpoint(ten.out / CHECKPOINT, arrays=False)
    saved = FieldConfig.from_dict(header["config"])  # resolved: numbers, for the scene's scale, which is kept
    assert header["scale"] == 10.0 and saved == ten.config and saved.road_height == 25.0
    assert np.allclose(ten.data.box, 10 * one.data.box)


def test_its_bakes_show_the_same_streets_10_times_as_far(fits, tiny_aerial):
    ground = load_transforms(tiny_aerial / "ground")
    camera, poses = ground.camera(0), ground.c2w
    far = poses.copy()
    far[:, :3, 3] *= 10
    for name, load, renderer in ((VOLUMETRIC_FILE, VolumetricField.load, VolumetricRenderer),
                                 (SURFACE_FILE, SurfaceField.load, SurfaceRenderer)):
        rgb1, depth1 = renderer(load(fits[1.0][1] / name)).render(poses, camera)
        rgb10, depth10 = renderer(load(fits[10.0][1] / name)).render(far, camera)
        assert psnr(rgb1 / 255.0, rgb10 / 255.0) > 35.0, name  # identical, as measured
        hit = np.isfinite(depth1) & np.isfinite(depth10)  # (the tiny fit's fog is too thin to end a volumetric ray)
        assert (np.isfinite(depth1) == np.isfinite(depth10)).mean() > 0.99, name
        assert np.allclose(depth10[hit], 10 * depth1[hit], rtol=0.01), name
    assert hit.mean() > 0.3  # the surface bake's rays end on something: the comparison is not vacuous
    surface = SurfaceField.load(fits[10.0][1] / SURFACE_FILE)
    assert surface.config["scale"] == 10.0 and surface.config["surface"]["fill_height"] == pytest.approx(1.5)
