"""The expert on real maps: the passenger car at city speed, among traffic, over every committed OpenStreetMap
extract (tests/data/osm), on routes that add up to --km per map.

Each map becomes a scene folder of just its roads (``nerfgym roads``' road_network.json); the env drives it with
the flat renderer. Prints, per map and in all: the kilometres driven and the intersections of the routes driven
to their end, the safety driver's
interventions, the collisions with other cars, the time to build the env and the time per km driven; and the
time per step against that of the reference town's ``outer`` route driven the same way in the same run (the
peer, among as many cars).

    python benchmarks/bench_city_drive.py --km 5 --speed 10 --traffic 20
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.deploy import SafetyDriver, deploy
from nerfgym.ingest.network import map_roads
from nerfgym.town.routes import tours

MAPS = Path(__file__).parents[1] / "tests" / "data" / "osm"


def drive_map(osm: Path, folder: Path, km: float, speed: float, traffic: int, seed: int) -> dict:
    """Drive the expert over routes of ``osm`` adding up to ``km``; the figures of :func:`main`'s table."""
    net, _, _ = map_roads(osm, folder / "road_network.json")
    t0 = time.perf_counter()
    gym.make("NerfCity-v0", scene=str(folder), renderer="flat")  # the scene, loaded once per process
    build = time.perf_counter() - t0
    routes = tours(net, km * 1000, shortest=200.0, seed=seed)
    total = {"km": 0.0, "intersections": 0, "interventions": 0, "collisions": 0, "finished": 0, "routes": 0,
             "steps": 0}
    t0 = time.perf_counter()
    for route in routes:
        nodes = route.name.split("->")
        steps = int(4 * route.length / (speed * 0.1)) + 200  # room to wait behind cars and at intersections
        r = deploy(None, tuple(nodes), renderer="flat", safety=SafetyDriver(max_steps=steps), seed=seed,
                   scene=str(folder), speed=speed, dt=0.1, traffic=traffic)
        total["km"] += driven(r["path"], speed * 0.1) / 1000
        total["intersections"] += len(nodes) if r["finished"] else 0
        total["interventions"] += r["interventions"]
        total["collisions"] += r["collisions"]
        total["finished"] += int(r["finished"])
        total["routes"] += 1
        total["steps"] += r["steps"]
    total["seconds"] = time.perf_counter() - t0
    total["build_s"] = build
    return total


def driven(path, step: float) -> float:
    """The distance [m] a drive's path (T, 3) covers, the safety driver's resets (jumps past twice a step) left
    out."""
    d = np.linalg.norm(np.diff(np.asarray(path)[:, :2], axis=0), axis=1)
    return float(d[d < 2 * step].sum())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--km", type=float, default=5.0, help="route length per map [km]")
    parser.add_argument("--speed", type=float, default=10.0, help="the car's speed [m/s]")
    parser.add_argument("--traffic", type=int, default=20, help="other cars")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--maps", nargs="*", default=None, help="map files (default: every committed one)")
    args = parser.parse_args(argv)
    maps = [Path(m) for m in args.maps] if args.maps else sorted(p for p in MAPS.iterdir() if p.suffix != ".md")
    t0 = time.perf_counter()
    peer = deploy(None, "outer", renderer="flat", seed=args.seed, traffic=args.traffic)
    peer_step = (time.perf_counter() - t0) / peer["steps"]
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for osm in maps:
            rows[osm.name] = drive_map(osm, Path(tmp) / osm.name.split(".")[0], args.km, args.speed, args.traffic,
                                       args.seed)
            r = rows[osm.name]
            print(f"{osm.name}: {r['km']:.1f} km, {r['intersections']} intersections on {r['routes']} routes "
                  f"({r['finished']} finished), {r['interventions']} interventions, {r['collisions']} collisions; "
                  f"env built in {r['build_s']:.1f} s, {r['seconds'] / max(r['km'], 1e-9):.1f} s per km", flush=True)
    km = sum(r["km"] for r in rows.values())
    seconds = sum(r["seconds"] for r in rows.values())
    print(f"all: {km:.1f} km through {sum(r['intersections'] for r in rows.values())} intersections, "
          f"{sum(r['interventions'] for r in rows.values())} interventions, "
          f"{sum(r['collisions'] for r in rows.values())} collisions, {seconds / km:.1f} s per km; a step takes "
          f"{seconds / sum(r['steps'] for r in rows.values()) / peer_step:.2f}x the reference town's outer route's "
          f"(same run, {peer['interventions']} interventions there)")
    print("reproduce: python benchmarks/bench_city_drive.py " + " ".join(sys.argv[1:] if argv is None else argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
