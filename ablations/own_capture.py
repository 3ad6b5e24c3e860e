"""A capture as a user's drone delivers it: how close do its poses come, and how well does the field fit?

Two parts, each against the fit on the exact poses of the same images, at the same budget:

* ``sfm``: the reference town's aerial images at a real drone's size (1024 x 768) with the poses removed and
  GPS-grade positions beside them (Gaussian, ``--gps-sigma`` per axis) go through ``nerfgym poses`` (pycolmap,
  the GPS similarity, the ground plane; written at 1/4 size, the size the fit trains at). Printed: images
  registered, the poses' error against the truth, and both fits' held-out aerial PSNR.
* ``refine``: the poses themselves carry GPS-grade noise (``--noise-m``, ``--noise-deg``), and the fit refines
  them (the dataset says its poses are noisy, so ``nerfgym fit`` does by default). Printed: the pose error before
  and after, and both fits' held-out aerial PSNR (the noisy fit's held-out views aligned against its frozen
  field, as ``nerfgym eval`` does).

Run: python ablations/own_capture.py --out OUT --part sfm|refine [--steps 4000] [--gps-sigma 0.1]
     [--neighbours 20] [--noise-m 0.1] [--noise-deg 2]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from nerfgym.capture import CaptureConfig, capture_town
from nerfgym.data import load_transforms
from nerfgym.field.config import FieldConfig
from nerfgym.field.evaluate import evaluate, pose_errors
from nerfgym.field.trainer import Trainer
from nerfgym.ingest.gps import user_capture
from nerfgym.ingest.sfm import PosesConfig, estimate_poses
from nerfgym.io import atomic_write_json
from nerfgym.scene_folder import ROADS_FILE, SCENE_FILE
from nerfgym.town import TownConfig

COMMAND = "python ablations/own_capture.py"


def exact_twin(dataset: Path, truth: dict[str, np.ndarray], box: list | None = None) -> Path:
    """``transforms_exact.json`` beside ``dataset``'s transforms.json: the same images with their true poses (by
    file name), flagged exact (no refinement), with ``box`` as the scene box if given."""
    meta = json.loads((dataset / "transforms.json").read_text())
    for frame in meta["frames"]:
        frame["transform_matrix"] = truth[Path(frame["file_path"]).name].tolist()
        frame.pop("true_transform_matrix", None)
    meta["nerfgym"]["pose_noise"] = False
    if box is not None:
        meta["nerfgym"]["scene_box"] = box
    path = dataset / "transforms_exact.json"
    atomic_write_json(path, meta)
    return path


def fit(dataset: Path, out: Path, config: FieldConfig) -> dict:
    t0 = time.perf_counter()
    tr = Trainer(dataset, out, config)
    tr.run(progress=True)
    metrics = evaluate(out, trainer=tr)
    return {"psnr": metrics["aerial_holdout"]["psnr"], "steps": tr.step, "seconds": time.perf_counter() - t0,
            "poses": metrics.get("poses"), "refined": tr.pose_refine}


def part_sfm(out: Path, config: FieldConfig, gps_sigma: float, neighbours: int) -> dict:
    town = out / "town_1024"
    if not (town / "aerial" / "transforms.json").exists():
        capture_town(town, TownConfig(), CaptureConfig(aerial_width=1024, aerial_height=768, ground_images=8),
                     progress=True, export_mesh=False)
    ref = load_transforms(town / "aerial")
    truth = {Path(p).name: c for p, c in zip(ref.file_paths, ref.c2w, strict=True)}
    user_capture(town / "aerial", out / "user", gps_sigma)
    dataset = out / "dataset"
    report = estimate_poses(out / "user" / "images", dataset, gps=out / "user" / "gps.csv",
                            config=PosesConfig(downscale=4, neighbours=neighbours))
    for name in (ROADS_FILE, SCENE_FILE):
        (dataset / name).write_bytes((town / "aerial" / name).read_bytes())
    got = load_transforms(dataset)
    true = np.stack([truth[Path(p).name] for p in got.file_paths])
    errors = pose_errors(got.c2w, true)
    position = np.linalg.norm(got.c2w[:, :3, 3] - true[:, :3, 3], axis=1)
    exact = exact_twin(dataset, truth, ref.metadata["scene_box"])
    return {"sfm": {"registered": report.registered, "images": report.images, "reprojection_px": report.reprojection_px,
                    "gps_median_m": report.gps_median_m, "seconds": report.seconds, "position_m": errors["position_m"],
                    "position_max_m": float(position.max()), "rotation_deg": errors["rotation_deg"],
                    "scene_box": got.metadata["scene_box"], "true_scene_box": ref.metadata["scene_box"]},
            "fit_sfm": fit(dataset, out / "fit_sfm", config), "fit_exact": fit(exact, out / "fit_exact", config)}


def part_refine(out: Path, config: FieldConfig, noise_m: float, noise_deg: float) -> dict:
    town = out / "town_noisy"
    if not (town / "aerial" / "transforms.json").exists():
        capture_town(town, TownConfig(), CaptureConfig(pose_noise_m=noise_m, pose_noise_deg=noise_deg),
                     progress=True, export_mesh=False)
    ref = load_transforms(town / "aerial")
    assert ref.true_c2w is not None
    exact = exact_twin(town / "aerial", {Path(p).name: c for p, c in zip(ref.file_paths, ref.true_c2w, strict=True)})
    return {"fit_noisy": fit(town / "aerial", out / "fit_noisy", config),
            "fit_exact": fit(exact, out / "fit_exact", config)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True)
    parser.add_argument("--part", choices=("sfm", "refine"), required=True)
    parser.add_argument("--steps", type=int, default=FieldConfig().max_steps,
                        help="fit budget (default: nerfgym fit's)")
    parser.add_argument("--gps-sigma", type=float, default=0.1, help="GPS noise per axis [m] (sfm)")
    parser.add_argument("--neighbours", type=int, default=PosesConfig().neighbours,
                        help="images each is matched with, by GPS (0: exhaustive) (sfm)")
    parser.add_argument("--noise-m", type=float, default=0.1, help="pose position noise [m] (refine)")
    parser.add_argument("--noise-deg", type=float, default=2.0, help="pose rotation noise per axis [deg] (refine)")
    args = parser.parse_args()
    out = Path(args.out) / args.part
    config = replace(FieldConfig(), max_steps=args.steps, max_minutes=60.0)
    result = (part_sfm(out, config, args.gps_sigma, args.neighbours) if args.part == "sfm"
              else part_refine(out, config, args.noise_m, args.noise_deg))
    atomic_write_json(out / "result.json", result)
    print(json.dumps(result, indent=1))
    if args.part == "sfm":
        s = result["sfm"]
        print(f"\nposes from images: registered {s['registered']} of {s['images']}, reprojection "
              f"{s['reprojection_px']:.2f} px; position error {100 * s['position_m']:.2f} cm mean "
              f"({100 * s['position_max_m']:.2f} max), rotation {s['rotation_deg']:.3f} deg mean")
    for name in [k for k in result if k.startswith("fit_")]:
        f = result[name]
        poses = f["poses"]
        moved = (f", poses {100 * poses['before']['position_m']:.1f} cm / {poses['before']['rotation_deg']:.2f} deg"
                 f" -> {100 * poses['after']['position_m']:.1f} cm / {poses['after']['rotation_deg']:.2f} deg"
                 if poses else "")
        print(f"{name}: held-out aerial PSNR {f['psnr']:.2f} dB, {f['steps']} steps, {f['seconds']:.0f} s"
              f"{', refined' if f['refined'] else ''}{moved}")
    mine = next(k for k in result if k.startswith("fit_") and k != "fit_exact")
    gap = result[mine]["psnr"] - result["fit_exact"]["psnr"]
    print(f"against the exact poses: {gap:+.2f} dB")
    print(f"reproduce: {COMMAND} --out {args.out} --part {args.part} --steps {args.steps}")


if __name__ == "__main__":
    main()
