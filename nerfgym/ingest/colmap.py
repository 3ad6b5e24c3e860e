"""pycolmap's structure from motion on the CPU (``nerfgym poses``, :mod:`.sfm`): SIFT features, matching and
incremental mapping in a work folder (its ``database.db`` and ``sparse/`` models)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path


def import_pycolmap():
    """pycolmap, imported after OpenCV: the other way round, their two zlibs clash and OpenCV's next PNG write
    aborts the process ("free(): invalid pointer")."""
    import cv2  # noqa: F401
    import pycolmap

    return pycolmap


def extract(images: Path, work: Path, config) -> float:
    """pycolmap's SIFT features of ``images`` (and their EXIF GPS, as pose priors) into WORK/database.db, as
    ``config`` (a :class:`~nerfgym.ingest.sfm.PosesConfig`) says; the seconds it took."""
    pycolmap = import_pycolmap()
    pycolmap.set_random_seed(config.seed)
    if work.exists():
        shutil.rmtree(work)
    (work / "sparse").mkdir(parents=True)
    t0 = time.perf_counter()
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.sift.max_num_features = config.max_features
    extraction.max_image_size = config.sfm_size or -1
    extraction.use_gpu = False
    pycolmap.extract_features(work / "database.db", images, camera_mode=pycolmap.CameraMode.SINGLE,
                              reader_options=pycolmap.ImageReaderOptions(camera_model=config.camera_model),
                              extraction_options=extraction, device=pycolmap.Device.cpu)
    return time.perf_counter() - t0


def reconstruct(images: Path, work: Path, config, pairs: list[tuple[str, str]] | None = None):
    """pycolmap's matching of the features :func:`extract` found (``pairs``, None: every pair) and incremental
    mapping in ``work``: the largest model (None if none), and the seconds each part took."""
    pycolmap = import_pycolmap()
    db = work / "database.db"
    times = {}
    t0 = time.perf_counter()
    if pairs is None:
        pycolmap.match_exhaustive(db, device=pycolmap.Device.cpu)
    else:
        listed = work / "pairs.txt"
        listed.write_text("".join(f"{a} {b}\n" for a, b in pairs))
        pycolmap.match_image_pairs(db, pairing_options=pycolmap.ImportedPairingOptions(match_list_path=str(listed)),
                                   device=pycolmap.Device.cpu)
    times["matching"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    options = pycolmap.IncrementalPipelineOptions()
    options.random_seed = config.seed
    models = pycolmap.incremental_mapping(db, images, work / "sparse", options)
    times["mapping"] = time.perf_counter() - t0
    if not models:
        return None, times
    return max(models.values(), key=lambda m: m.num_reg_images()), times
