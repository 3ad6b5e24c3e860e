"""``nerfgym roads`` and ``nerfgym poses``: a user's own map and drone images into nerfgym's formats.

``roads`` reads an OpenStreetMap export and writes a ``road_network.json`` and a PNG of its lanes beside it
(:mod:`nerfgym.ingest.osm`); ``poses`` reads a folder of images (and GPS positions) and writes a
``transforms.json`` in nerfgym's world frame (:mod:`nerfgym.ingest.sfm`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfgym.cli.args import CommandParser, add_config_args, config_from_args, nonnegative_float


def add_roads(sub: argparse._SubParsersAction) -> None:
    """The ``roads`` subcommand's parser."""
    parser = sub.add_parser("roads", help="build a road network from an OpenStreetMap export",
                            description="Read the drivable ways of an OpenStreetMap file (.osm XML or .osm.pbf) and "
                                        "write highway-env's road network as OUT (road_network.json), with a PNG "
                                        "of its lanes beside it. Intersections are named by their OSM node ids.")
    parser.add_argument("--osm", required=True, help="the OpenStreetMap export")
    parser.add_argument("--out", required=True, help="the road network JSON to write (e.g. mycity/road_network.json)")
    parser.add_argument("--origin", default=None,
                        help="LAT,LON[,ALT] of the world frame's origin (default: the centre of the map); give "
                             "nerfgym poses the same, so that the cameras and the roads share the frame")
    parser.add_argument("--corner-radius", type=nonnegative_float, default=None, dest="corner_radius",
                        help="kerb radius at intersections [m] (default: 2/3 of the lane width)")
    parser.add_argument("--lane-width", type=nonnegative_float, default=None, dest="lane_width",
                        help="lane width [m] where a way has no width tag (default: per road class)")
    parser.add_argument("--route", action="append", default=None,
                        help="check a route: OSM node ids separated by spaces, the shortest way between each two "
                             "(repeat for more)")
    parser.set_defaults(func=run_roads)


def run_roads(args: argparse.Namespace) -> None:
    from nerfgym.ingest.geo import LocalFrame
    from nerfgym.ingest.network import map_roads, save_map
    from nerfgym.town.roads import lane_indices
    from nerfgym.town.routes import Route

    origin = LocalFrame.parse(args.origin) if args.origin else None
    out = Path(args.out)
    net, roads, notes = map_roads(args.osm, None, origin, args.corner_radius, args.lane_width)
    routes = [Route.build(net, r.split()) for r in args.route or []]  # checked before anything is written
    save_map(out, net, roads, args.corner_radius, args.lane_width)
    for note in notes[:20]:
        print(f"nerfgym roads: {note}")
    if len(notes) > 20:
        print(f"nerfgym roads: ... and {len(notes) - 20} more pieces split or left out")
    plot_lanes(net, out.with_suffix(".png"), routes)
    f = roads.frame
    skipped = ", ".join(f"{k} x{v}" for k, v in sorted(roads.skipped.items()))
    print(f"wrote {out}: {len(roads.ways)} drivable ways, {len(lane_indices(net))} lanes, origin {f.lat:.7f},"
          f"{f.lon:.7f}" + (f"; left out {skipped}" if skipped else "") + f"; its lanes in {out.with_suffix('.png')}")
    for r in routes:
        print(f"route {r.name}: {r.length:.1f} m through {len(r.lanes)} lanes")


def plot_lanes(net, path: Path, routes=()) -> None:
    """Every lane's centre line (roads dark, connectors light) and the routes over them, in world metres."""
    import numpy as np
    from matplotlib.collections import LineCollection

    from nerfgym.plots import pyplot, save_figure
    from nerfgym.town.roads import PolylineLane, is_road_segment, lane_indices

    lines: dict[bool, list[np.ndarray]] = {True: [], False: []}
    for idx in lane_indices(net):
        lane = net.get_lane(idx)
        xy = lane.points if isinstance(lane, PolylineLane) else np.array(  # a map's lanes: their own points
            [lane.position(s, 0.0) for s in np.linspace(0, lane.length, max(2, min(int(lane.length * 4) + 2, 50)))])
        lines[is_road_segment(idx)].append(xy)
    fig, ax = pyplot().subplots(figsize=(7, 7), dpi=110)
    for road, colour in ((False, "0.7"), (True, "0.25")):
        ax.add_collection(LineCollection(lines[road], colors=colour, linewidths=0.8))
    for r in routes:
        ax.plot(r.xy[:, 0], r.xy[:, 1], lw=2.5, alpha=0.7, label=r.name[:40])
    if routes:
        ax.legend(fontsize=7)
    ax.autoscale()
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    save_figure(fig, path)


def add_poses(sub: argparse._SubParsersAction) -> None:
    """The ``poses`` subcommand's parser."""
    from nerfgym.ingest.sfm import PosesConfig

    parser = sub.add_parser("poses", help="camera poses from aerial images (structure from motion, pycolmap)",
                            description="Reconstruct the cameras of a folder of aerial images with pycolmap (SIFT, "
                                        "matching, incremental mapping, on the CPU), estimate the lens and write "
                                        "OUT/transforms.json with the undistorted images, in nerfgym's world frame: "
                                        "metres, z up, the ground at z = 0, x east. Scale and heading come from "
                                        "--gps, --known-distance, or else the images' own EXIF GPS.",
                            configure=configure_poses)
    parser.add_argument("images", help="folder of the aerial images (one camera, one size)")
    parser.add_argument("--out", required=True, help="dataset folder to write (transforms.json, images/, colmap/)")
    parser.add_argument("--gps", default=None,
                        help="CSV of camera positions: header name,x,y,z (world metres) or name,lat,lon,alt "
                             "(default: the GPS in the images' EXIF)")
    parser.add_argument("--origin", default=None,
                        help="LAT,LON[,ALT] of the world frame's origin for latitudes and longitudes (default: their "
                             "centre, printed); give nerfgym roads the same, so that the cameras and the roads share "
                             "the frame")
    parser.add_argument("--known-distance", nargs=3, default=None, dest="known_distance",
                        metavar=("IMAGE_A", "IMAGE_B", "METRES"),
                        help="without GPS: two images whose camera centres are METRES apart set the scale")
    parser.add_argument("--roads", default=None, help="a road network JSON to copy beside the dataset (the fit's road "
                                                      "prior reads it there)")
    add_config_args(parser, PosesConfig)
    parser.set_defaults(func=run_poses)


def configure_poses(parser: CommandParser, args: argparse.Namespace) -> None:
    """``args.poses_config`` and the known distance's number from the flags."""
    from nerfgym.ingest.sfm import PosesConfig

    args.poses_config = config_from_args(parser, PosesConfig, args)
    if args.known_distance is not None:
        a, b, metres = args.known_distance
        try:
            args.known_distance = (a, b, float(metres))
        except ValueError:
            parser.error(f"argument --known-distance: expected IMAGE_A IMAGE_B METRES, got {metres!r} for METRES")


def run_poses(args: argparse.Namespace) -> None:
    import shutil

    from nerfgym.ingest.geo import LocalFrame
    from nerfgym.ingest.sfm import estimate_poses
    from nerfgym.scene_folder import ROADS_FILE
    from nerfgym.town.roads import load_road_network

    if args.roads:
        load_road_network(args.roads)  # refused before the reconstruction, not after
    origin = LocalFrame.parse(args.origin) if args.origin else None
    report = estimate_poses(args.images, args.out, gps=args.gps, origin=origin, known_distance=args.known_distance,
                            config=args.poses_config)
    if args.roads:
        shutil.copyfile(args.roads, Path(args.out) / ROADS_FILE)
    took = ", ".join(f"{k} {v:.0f} s" for k, v in report.seconds.items())
    print(f"wrote {Path(args.out) / 'transforms.json'}: {report.summary()} ({took})")
    if report.origin is not None and origin is None:
        o = report.origin
        print(f"origin {o['lat']:.7f},{o['lon']:.7f} (the GPS centre): give nerfgym roads --origin "
              f"{o['lat']:.7f},{o['lon']:.7f} for roads in the same frame")
