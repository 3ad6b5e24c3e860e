"""A real drone capture (tests/data/drone/brighton_beach: 18 DJI photos, GPS in their EXIF) through ``nerfgym
poses`` as it comes: no GPS file, no origin, no flag (slow: about 3 minutes)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from nerfgym.cli import main

CAPTURE = Path(__file__).parent / "data" / "drone" / "brighton_beach"
GPS_CENTRE = (46.842657, -91.994008)  # the mean of the images' EXIF positions (tests/data/drone/PROVENANCE.md)


@pytest.mark.slow
def test_poses_reconstructs_a_real_drone_capture_from_its_exif_gps(tmp_path, capsys):
    assert main(["poses", str(CAPTURE), "--out", str(tmp_path / "aerial")]) == 0
    out = capsys.readouterr().out
    printed = re.search(r"origin (-?[0-9.]+),(-?[0-9.]+) \(the GPS centre\)", out)  # as nerfgym roads prints it
    assert printed and (float(printed[1]), float(printed[2])) == pytest.approx(GPS_CENTRE, abs=1e-6)
    meta = json.loads((tmp_path / "aerial" / "transforms.json").read_text())
    sfm = meta["nerfgym"]["sfm"]
    assert sfm["registered"] >= 0.9 * sfm["images"] and sfm["reprojection_px"] < 1.0, sfm
    assert sfm["gps_median_m"] is not None and sfm["gps_median_m"] < 1.0, sfm  # 0.34 m measured
    assert sfm["origin"]["lat"] == pytest.approx(GPS_CENTRE[0], abs=1e-6)
    assert sfm["lens"]["model"] == "SIMPLE_RADIAL" and meta["camera_model"] == "PINHOLE"  # undistorted
    assert meta["nerfgym"]["scale"] == 10.0  # real metres: the fit's defaults are full size
    c2w = np.array([f["transform_matrix"] for f in meta["frames"]])
    height = np.median(c2w[:, 2, 3])
    assert 35 < height < 55  # the drone flew about 40 m above its take-off point
    lo, hi = np.array(meta["nerfgym"]["scene_box"])
    assert hi[2] >= 15.0 and lo[2] <= 0.0  # the trees (about 15 m) are in the box
    assert (hi[:2] - lo[:2] > 100).all()  # 85 m of camera positions and what they see around them
    assert len(list((tmp_path / "aerial" / "images").iterdir())) == sfm["registered"]
    assert (tmp_path / "aerial" / "points3d.npz").exists()  # the fit's points prior


def test_images_without_enough_exif_gps_are_refused_naming_the_flags(tmp_path, capsys):
    """One photo keeps its EXIF, two lose it (OpenCV writes none): no scale without --gps or --known-distance."""
    import shutil

    import cv2

    folder = tmp_path / "images"
    folder.mkdir()
    names = sorted(CAPTURE.iterdir())[:3]
    shutil.copy(names[0], folder / names[0].name)
    for p in names[1:]:
        cv2.imwrite(str(folder / p.name), cv2.imread(str(p)))
    assert main(["poses", str(folder), "--out", str(tmp_path / "aerial")]) == 2
    err = capsys.readouterr().err
    assert "1 of 3 images have GPS in their EXIF" in err and "--gps FILE, or --known-distance" in err
    assert not (tmp_path / "aerial" / "transforms.json").exists()


def test_an_image_shrunk_with_its_old_exif_size_is_named_as_it_would_mislead_the_focal_prior(tmp_path):
    """A camera that writes its focal plane's resolution (Canon's, in the caliterra capture) gives structure from
    motion its focal length in pixels of the size in the EXIF: shrunk 5x with the tags kept, the prior is 5x off."""
    from PIL import Image

    from nerfgym.ingest.gps import EXIF_IFD, GPS_IFD, PIXEL_X, PIXEL_Y, PLANE_X, PLANE_Y, has_exif_gps

    with Image.open(sorted(CAPTURE.iterdir())[0]) as im:
        exif = im.getexif()
        tags = exif.get_ifd(EXIF_IFD)
        exif.get_ifd(GPS_IFD)
        tags.update({PIXEL_X: 4 * im.width, PIXEL_Y: 4 * im.height, PLANE_X: 16393.4, PLANE_Y: 16393.4,
                     0xA210: 2})  # 0xA210: the focal plane's unit, the inch
        im.save(tmp_path / "stale.jpg", exif=exif.tobytes())
        tags.update({PIXEL_X: im.width, PIXEL_Y: im.height})
        im.save(tmp_path / "kept.jpg", exif=exif.tobytes())
    with pytest.warns(UserWarning, match=r"stale.jpg: its EXIF says 3200 x 1800 pixels but the image is 800 x 450"):
        assert has_exif_gps(tmp_path / "stale.jpg")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert has_exif_gps(tmp_path / "kept.jpg")


@pytest.mark.parametrize("capture", ["brighton_beach", "caliterra"])
def test_the_committed_captures_carry_their_gps_and_a_size_their_exif_agrees_with(capture):
    """Every committed photo has GPS in its EXIF and, where its camera writes a focal-plane resolution, the EXIF
    size of the image as shrunk (tests/data/drone/reduce.py), so the focal prior holds."""
    import warnings

    from nerfgym.ingest.gps import has_exif_gps

    photos = sorted((CAPTURE.parent / capture).iterdir())
    assert len(photos) == {"brighton_beach": 18, "caliterra": 75}[capture]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert all(has_exif_gps(p) for p in photos)
