"""Where a drone's images were taken: GPS positions from a CSV or from the images' own EXIF, in world metres
(``nerfgym poses``, :mod:`.sfm`).

A CSV's header is ``name,x,y,z`` (world metres) or ``name,lat,lon,alt`` (degrees and metres); without a CSV,
pycolmap's image reader takes each image's EXIF GPS tags (the standard GPSLatitude, GPSLongitude and GPSAltitude,
which DJI drones write too) into its database's pose priors. Latitudes and longitudes become metres in the frame of
an origin (:class:`~nerfgym.ingest.geo.LocalFrame`): the one given, else the positions' centre.
"""

from __future__ import annotations

import csv
import os
import warnings
from pathlib import Path

import numpy as np

from nerfgym.errors import DatasetError
from nerfgym.ingest.geo import LocalFrame, check_origin
from nerfgym.io import atomic_write_bytes, write_png


def read_gps(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], bool]:
    """Image name -> position (3,) from a GPS CSV (``name,x,y,z`` or ``name,lat,lon,alt``), and whether the
    positions are latitude, longitude and altitude (:func:`to_world` places them)."""
    path = Path(path)
    try:
        rows = list(csv.DictReader(path.read_text().splitlines()))
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: not readable ({type(e).__name__}: {e})") from None
    header = set(rows[0]) if rows else set()
    if {"name", "x", "y", "z"} <= header:
        keys, geodetic = ("x", "y", "z"), False
    elif {"name", "lat", "lon", "alt"} <= header:
        keys, geodetic = ("lat", "lon", "alt"), True
    else:
        raise DatasetError(f"{path}: expected a CSV header 'name,x,y,z' or 'name,lat,lon,alt', got "
                           f"{sorted(header) or 'no rows'}")
    positions = {}
    for k, row in enumerate(rows):
        try:
            positions[row["name"]] = np.array([float(row[c]) for c in keys])
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: row {k + 2}: expected numbers in {', '.join(keys)}, got "
                               f"{[row.get(c) for c in keys]}") from None
        if not np.isfinite(positions[row["name"]]).all():
            raise DatasetError(f"{path}: row {k + 2}: NaN or infinite position")
    return positions, geodetic


EXIF_IFD, GPS_IFD = 0x8769, 0x8825  # the EXIF blocks: the camera's tags, the GPS tags
PIXEL_X, PIXEL_Y, PLANE_X, PLANE_Y = 0xA002, 0xA003, 0xA20E, 0xA20F  # the image's size, the focal plane's px per unit
GPS_LATITUDE = 2


def has_exif_gps(path: Path) -> bool:
    """Whether ``path``'s EXIF holds a GPS latitude, read without decoding its pixels. Warns where the EXIF gives
    the image another size than it has (shrunk by a tool that kept the tags): pycolmap would take its focal length
    prior from the focal-plane resolution of the old size."""
    from PIL import Image

    with Image.open(path) as im:
        exif = im.getexif()
        tags = exif.get_ifd(EXIF_IFD)
        width = tags.get(PIXEL_X)
        if PLANE_X in tags and width and width != im.width:
            warnings.warn(f"{path}: its EXIF says {width} x {tags.get(PIXEL_Y)} pixels but the image is {im.width} x "
                          f"{im.height}, so structure from motion's focal length prior is {width / im.width:.3g}x "
                          "too long; shrink images with a tool that updates those tags (tests/data/drone/reduce.py)",
                          stacklevel=2)
        return GPS_LATITUDE in exif.get_ifd(GPS_IFD)


def exif_gps(database: str | os.PathLike) -> dict[str, np.ndarray]:
    """Image name -> (latitude, longitude, altitude) from the EXIF GPS tags that pycolmap's feature extraction
    kept in ``database`` as pose priors (images without them are left out)."""
    from nerfgym.ingest.colmap import import_pycolmap

    pycolmap = import_pycolmap()
    db = pycolmap.Database.open(str(database))
    try:
        names = {im.image_id: im.name for im in db.read_all_images()}
        priors = db.read_all_pose_priors()
    finally:
        db.close()
    wgs84 = pycolmap.PosePriorCoordinateSystem.WGS84
    return {names[p.corr_data_id.id]: np.array(p.position, dtype=np.float64) for p in priors
            if p.coordinate_system == wgs84 and p.corr_data_id.id in names and np.isfinite(p.position).all()}


def to_world(positions: dict[str, np.ndarray], geodetic: bool, origin: LocalFrame | None,
             source: str) -> tuple[dict[str, np.ndarray], LocalFrame | None]:
    """``positions`` in world metres, and the origin used: latitudes and longitudes in ``origin``'s frame, or with
    none their centre's (at altitude 0: the ground plane sets z later); world metres as they are."""
    if not geodetic:
        return positions, None
    v = np.array(list(positions.values()))
    if origin is None:
        origin = LocalFrame(float(v[:, 0].mean()), float(v[:, 1].mean()))
    check_origin(origin, v[:, :2].min(0), v[:, :2].max(0), f"{source}: origin", "the GPS positions")
    return dict(zip(positions, origin.to_local(v[:, 0], v[:, 1], v[:, 2]), strict=True)), origin


def gps_pairs(positions: dict[str, np.ndarray], names: list[str], k: int) -> list[tuple[str, str]]:
    """Each image with the images of its k nearest GPS positions, horizontally (altitude is GPS's worst axis, and
    drifts), each pair once (images without a position are left out: ``reconstruct`` matches those with every
    image)."""
    from scipy.spatial import cKDTree

    have = [n for n in names if n in positions]
    xy = np.array([positions[n][:2] for n in have])
    _, nearest = cKDTree(xy).query(xy, min(k + 1, len(have)))
    pairs = {tuple(sorted((have[i], have[j]))) for i, row in enumerate(nearest) for j in row if i != j}
    pairs |= {tuple(sorted((a, b))) for a in names if a not in positions for b in names if b != a}
    return sorted(pairs)  # type: ignore[arg-type]


def user_capture(dataset: str | os.PathLike, out: str | os.PathLike, gps_sigma: float, seed: int = 0,
                 frame: LocalFrame | None = None) -> Path:
    """A capture as a user's drone delivers it, made from a reference dataset (``nerfgym town``'s aerial
    transforms.json): OUT/images without poses, and OUT/gps.csv with each camera centre off by Gaussian noise of
    ``gps_sigma`` [m] per axis; as latitude, longitude and altitude around ``frame`` if given. Returns OUT."""
    from nerfgym.data.transforms import load_transforms

    ds = load_transforms(dataset)
    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([seed, 30])
    truth = ds.true_c2w if ds.true_c2w is not None else ds.c2w
    xyz = truth[:, :3, 3] + rng.normal(0.0, gps_sigma, (len(ds), 3))
    names = [f"{Path(p).stem}.png" for p in ds.file_paths]
    for name, img in zip(names, ds.images, strict=True):
        write_png(out / "images" / name, img)
    if frame is not None:
        lat, lon = frame.to_geodetic(xyz[:, :2])
        lines = ["name,lat,lon,alt"] + [f"{n},{a:.9f},{b:.9f},{c + frame.alt:.4f}"
                                        for n, a, b, c in zip(names, lat, lon, xyz[:, 2], strict=True)]
    else:
        lines = ["name,x,y,z"] + [f"{n},{p[0]:.4f},{p[1]:.4f},{p[2]:.4f}" for n, p in zip(names, xyz, strict=True)]
    atomic_write_bytes(out / "gps.csv", ("\n".join(lines) + "\n").encode())
    return out
