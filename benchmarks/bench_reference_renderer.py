"""Reference renderer and `nerfgym town` speed, each against a peer measured in the same run.

1. Shaded rendering (Embree hits, ground texture, windows, shadow rays, sky) in rays/s, against
   trimesh's stock first-hit query ``mesh.ray.intersects_location(multiple_hits=False)`` on the same
   rays, which finds hit points only.
2. The whole default `nerfgym town` (100 aerial images at 256x192, 200 ground images at 128x96, PNG
   writing, previews) against rendering those same images without writing anything.

Run: python benchmarks/bench_reference_renderer.py
"""

from __future__ import annotations

import platform
import sys
import tempfile
import time

import numpy as np

from nerfgym.cameras import Camera, camera_rays
from nerfgym.capture import CaptureConfig, aerial_poses, capture_town, ground_poses
from nerfgym.render.reference import ReferenceRenderer
from nerfgym.town import TownConfig, build_town

COMMAND = "python benchmarks/bench_reference_renderer.py"


def best_of(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    town = build_town(TownConfig())
    renderer = ReferenceRenderer(town)
    cfg = CaptureConfig()
    cam = Camera.from_fov(cfg.aerial_width, cfg.aerial_height, cfg.aerial_hfov)
    poses = aerial_poses(town, cfg)[:20]
    n_rays = len(poses) * cam.width * cam.height
    ours = best_of(lambda: renderer.render(poses, cam))
    o, d = camera_rays(poses, cam)
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    mesh = renderer.meshes.mesh
    mesh.ray.intersects_location(o[:10], d[:10], multiple_hits=False)  # build the BVH outside the timing
    peer = best_of(lambda: mesh.ray.intersects_location(o, d, multiple_hits=False))

    ground_cam = Camera.from_fov(cfg.ground_width, cfg.ground_height, cfg.car_hfov_deg)
    all_aerial = aerial_poses(town, cfg)
    all_ground = ground_poses(town, cfg, np.random.default_rng(0))
    t0 = time.perf_counter()
    renderer.render(all_aerial, cam)
    renderer.render(all_ground, ground_cam)
    render_only = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        capture_town(tmp, TownConfig(), cfg, progress=False)
        town_cmd = time.perf_counter() - t0

    print(f"machine: {platform.processor() or platform.machine()}, python {sys.version.split()[0]}")
    print(f"shaded reference render: {n_rays / ours / 1e6:.2f} Mrays/s ({n_rays} primary rays, 20 aerial views)")
    print(f"trimesh intersects_location, first hit only: {n_rays / peer / 1e6:.2f} Mrays/s")
    print(f"ratio shaded / trimesh first-hit: {peer / ours:.2f}x the peer's throughput")
    print(f"nerfgym town (default, 100 + 200 images, written): {town_cmd:.1f} s")
    print(f"rendering the same images only: {render_only:.1f} s (town = {town_cmd / render_only:.2f}x render-only)")
    print(f"reproduce: {COMMAND}")


if __name__ == "__main__":
    main()
