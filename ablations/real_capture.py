"""A real drone capture through the whole chain, as a user runs it: ``nerfgym poses`` -> ``nerfgym roads`` ->
``nerfgym fit`` -> ``nerfgym bake`` -> ``gym.make(scene=...)`` -> the expert's drive.

By default the committed capture (tests/data/drone/brighton_beach: 18 DJI photos with GPS in their EXIF) and its
hand-traced roads; ``--capture caliterra`` the other (75 photos of a construction tract). Prints the
reconstruction, the held-out aerial PSNR (over every pixel, and over the pixels a training view sees), the expert's
drive on the scene's default route, and writes a picture of the held-out views (the photo | the field) and of the
car's view to ``--figure``. A stage whose output is in OUT is not run again (OUT/aerial/transforms.json,
OUT/field/metrics.json, OUT/scene/scene.json).

Run: python ablations/real_capture.py --out OUT [--capture caliterra] [--figure docs/images/real_capture.png]
     [--fit-args "--max-steps 2000"]
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "drone"
COMMAND = "python ablations/real_capture.py"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="working folder (aerial/, field/, scene/)")
    parser.add_argument("--capture", default="brighton_beach", help="a committed capture: tests/data/drone/NAME/ "
                        "and NAME_roads.osm (brighton_beach, caliterra)")
    parser.add_argument("--images", default=None, help="the drone's images (default: the capture's)")
    parser.add_argument("--osm", default=None, help="the roads, as an OSM file (default: the capture's)")
    parser.add_argument("--fit-args", default="", help="more nerfgym fit flags, e.g. '--max-steps 2000'")
    parser.add_argument("--figure", default=None, help="PNG of held-out views and the car's view")
    args = parser.parse_args(argv)

    import gymnasium as gym

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.agents.deploy import deploy
    from nerfgym.cli import main as cli

    out = Path(args.out)
    images, osm = args.images or str(DATA / args.capture), args.osm or str(DATA / f"{args.capture}_roads.osm")
    aerial, field, scene = out / "aerial", out / "field", out / "scene"
    if not (aerial / "transforms.json").exists():
        assert cli(["poses", images, "--out", str(aerial)]) == 0
    sfm = json.loads((aerial / "transforms.json").read_text())["nerfgym"]["sfm"]
    origin = f"{sfm['origin']['lat']:.7f},{sfm['origin']['lon']:.7f}"
    assert cli(["roads", "--osm", osm, "--origin", origin, "--out", str(aerial / "road_network.json")]) == 0
    if not (field / "metrics.json").exists():
        assert cli(["fit", str(aerial), "--out", str(field), "--quiet", *shlex.split(args.fit_args)]) == 0
    if not (scene / "scene.json").exists():
        assert cli(["bake", str(field), "--out", str(scene), "--roads", str(aerial / "road_network.json")]) == 0
    fit = json.loads((field / "metrics.json").read_text())["metrics"]
    held = fit["aerial_holdout"]
    env = gym.make("NerfCity-v0", scene=str(scene))
    city = env.unwrapped
    drive = deploy(None, tuple(city.route.name.split("->")), renderer="surface", scene=str(scene))
    print(f"poses: {sfm['registered']} of {sfm['images']} images, {sfm['reprojection_px']:.2f} px, GPS residual "
          f"{sfm['gps_median_m']:.2f} m")
    clock = " (stopped by the clock)" if fit["stopped_by_clock"] else ""
    print(f"fit: {fit['steps']} steps in {fit['seconds'] / 60:.1f} min{clock}: held-out aerial PSNR "
          f"{held['psnr']:.2f} dB over every pixel of {held['views']} views, {held['psnr_seen']:.2f} dB over the "
          f"{held['seen_share']:.0%} a training view sees")
    print(f"env: scale {city.scene.scale:.2f}, car {city.config.car}, route {city.route.name} "
          f"({city.route.length:.0f} m); the expert: {drive['interventions']} interventions, finished "
          f"{drive['finished']}")
    if args.figure:
        figure(field, env, Path(args.figure))
    fit_args = f" --fit-args {shlex.quote(args.fit_args)}" if args.fit_args else ""
    print(f"reproduce: {COMMAND} --out {args.out} --capture {args.capture}{fit_args}")
    return 0


def figure(field: Path, env, path: Path) -> None:
    """Two held-out views (photo | field) over the car's first view of the baked scene."""
    import cv2

    from nerfgym.field.backend import render_image
    from nerfgym.field.trainer import Trainer
    from nerfgym.io import write_png

    tr = Trainer.from_run(field)
    rows = []
    for i in tr.data.held_idx[:2]:
        rgb = render_image(tr.field, tr.current_poses()[i], tr.data.camera)[0]
        rows.append(np.concatenate([tr.data.images[i], np.clip(rgb, 0, 1)], 1))
    top = np.concatenate(rows, 0)
    obs, _ = env.reset(seed=0)
    car = cv2.resize(obs, (top.shape[1], round(obs.shape[0] * top.shape[1] / obs.shape[1])),
                     interpolation=cv2.INTER_NEAREST).astype(np.float32) / 255
    picture = (np.concatenate([top, car], 0) * 255 + 0.5).astype(np.uint8)
    width = min(800, picture.shape[1])
    write_png(path, cv2.resize(picture, (width, round(picture.shape[0] * width / picture.shape[1])),
                               interpolation=cv2.INTER_AREA))
    print(f"wrote {path}")


if __name__ == "__main__":
    raise SystemExit(main())
