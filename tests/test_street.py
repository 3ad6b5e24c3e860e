"""Street views judged against the reference town: per-class metrics and cross-domain retrieval."""

import numpy as np
import pytest

from nerfgym.data.transforms import load_transforms
from nerfgym.field.street import class_metrics, descriptors, lane_grid, retrieval_error
from nerfgym.town.config import CLASSES


@pytest.fixture(scope="module")
def ground(tiny_aerial):
    return load_transforms(tiny_aerial / "ground")


def test_class_metrics_pool_each_class(ground):
    ref = ground.images.astype(np.float64) / 255
    depth, labels = ground.depth, ground.semantics
    same = class_metrics(ref, depth, np.ones(depth.shape), ref, depth, labels)
    assert {"sky", "road", "house"} <= set(same) <= set(CLASSES)
    assert sum(r["share"] for r in same.values()) == pytest.approx(1.0)
    assert all(r["psnr"] > 100 and r["ssim"] == pytest.approx(1.0) for r in same.values())
    assert "depth_mae" not in same["sky"] and same["road"]["depth_mae"] == 0.0
    grey = class_metrics(np.full_like(ref, 0.5), depth + 0.5, np.zeros(depth.shape), ref, depth, labels)
    assert all(r["psnr"] < 20 for r in grey.values()) and grey["road"]["depth_mae"] == pytest.approx(0.5)
    assert grey["sky"]["opacity"] == 0.0


def test_retrieval_finds_the_place_when_both_sides_are_the_town(ground, tiny_aerial, renderer):
    """The oracle: reference views looked up among reference renders of the lane grid land where they were
    taken (the town's blocks look alike, so this checks the descriptor, not just the bookkeeping)."""
    from nerfgym.cameras import CarCamera
    from nerfgym.town.roads import load_road_network

    grid = lane_grid(load_road_network(tiny_aerial / "ground" / "road_network.json"), spacing=0.1)
    assert len(grid) > 500 and np.ptp(grid[:, 2]) > 3  # every lane, every direction
    db_c2w = CarCamera().c2w(grid[:, 0], grid[:, 1], grid[:, 2])
    cam = ground.camera(0)
    db = np.concatenate([renderer.render(db_c2w[a:a + 64], cam)[0] for a in range(0, len(db_c2w), 64)])
    r = retrieval_error(ground.images, ground.c2w[:, :2, 3], db, db_c2w[:, :2, 3])
    assert r["median_m"] < 0.1 and r["within_0.5m"] >= 0.75 and r["queries"] == len(ground)
    shuffled = retrieval_error(ground.images[::-1], ground.c2w[:, :2, 3], db, db_c2w[:, :2, 3])
    assert shuffled["median_m"] > 1.0  # the wrong images for those places


def test_descriptors_are_normalised_and_ignore_brightness():
    rng = np.random.default_rng(0)
    images = rng.integers(0, 200, (3, 24, 32, 3)).astype(np.uint8)
    d = descriptors(images)
    assert d.shape == (3, 16 * 12 * 3) and np.allclose(np.linalg.norm(d, axis=1), 1)
    assert np.allclose(descriptors(images + 40), d, atol=1e-5)  # an exposure offset changes nothing


def test_field_retrieval_and_classes_in_eval(tiny_run):
    from nerfgym.field.evaluate import evaluate

    run, trainer = tiny_run
    street = evaluate(run, trainer=trainer, n_street=12)["street"]
    assert {"sky", "road", "house"} <= set(street["classes"])
    r = street["retrieval"]
    assert r["queries"] == 12 and r["database"] > 500 and 0 <= r["median_m"] < 20
