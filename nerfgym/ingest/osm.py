"""Roads from OpenStreetMap: an OSM export (XML or PBF) -> its drivable ways (``nerfgym roads --osm``).

Read with osmium: the ways tagged ``highway`` = a drivable class (:data:`DRIVABLE`), their ``lanes``,
``lanes:forward``, ``lanes:backward``, ``oneway`` and ``width`` [m], and their nodes' positions, projected to
world metres by :class:`~nerfgym.ingest.geo.LocalFrame`. :mod:`nerfgym.ingest.network` builds the road network
of them; :func:`town_osm` writes the reference town's roads as a mapper would draw them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nerfgym.errors import ArtifactError
from nerfgym.ingest.geo import LocalFrame, check_origin
from nerfgym.town.config import TownConfig
from nerfgym.town.roads import intersection_centres, intersection_name

DRIVABLE = ("motorway", "trunk", "primary", "secondary", "tertiary", "unclassified", "residential",
            "living_street", "service", "road")
"""``highway`` values that carry cars; their ``_link`` forms count too. Footways, cycleways, tracks... do not."""
LANE_WIDTH = {"motorway": 3.6, "trunk": 3.5, "primary": 3.5, "secondary": 3.25, "tertiary": 3.0,
              "unclassified": 3.0, "residential": 3.0, "living_street": 2.75, "service": 2.75, "road": 3.0}
"""Lane width [m] per road class where a way has no ``width`` tag (typical European and US values)."""


@dataclass
class OsmWay:
    """A drivable way: its OSM id, node ids, tags and node positions (M, 2) [m] in the world frame."""

    id: int
    nodes: list[int]
    tags: dict[str, str]
    xy: np.ndarray


@dataclass
class OsmRoads:
    """What :func:`read_osm` keeps of a file: the frame it projected into and the drivable ways."""

    path: Path
    frame: LocalFrame
    ways: list[OsmWay]
    skipped: dict[str, int] = field(default_factory=dict)  # highway value -> ways left out


def read_osm(path: str | os.PathLike, origin: LocalFrame | None = None) -> OsmRoads:
    """The drivable ways of an OSM file, projected around ``origin`` (default: the centre of the file's box, or of
    the roads' nodes where it states none). An origin off the map (by more than half its size) is refused: most
    often it is a LON,LAT given for a LAT,LON."""
    import osmium

    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: file not found (expected an OpenStreetMap export, .osm or .osm.pbf)")
    raw: list[tuple[int, list[int], dict[str, str], list[tuple[float, float]]]] = []
    skipped: dict[str, int] = {}
    try:
        for obj in osmium.FileProcessor(str(path)).with_locations():
            if not isinstance(obj, osmium.osm.Way) or "highway" not in obj.tags:
                continue
            kind = obj.tags["highway"]
            if kind.removesuffix("_link") not in DRIVABLE:
                skipped[kind] = skipped.get(kind, 0) + 1
                continue
            refs = [n.ref for n in obj.nodes]
            raw.append((obj.id, refs, dict(obj.tags), [(n.lat, n.lon) for n in obj.nodes]))
    except osmium.InvalidLocationError:
        raise ArtifactError(f"{path}: a way refers to a node the file does not hold (export the area with its "
                            "nodes, e.g. OpenStreetMap's Export button or osmium extract)") from None
    except RuntimeError as e:
        raise ArtifactError(f"{path}: not readable as an OpenStreetMap file ({e})") from None
    if not raw:
        found = ", ".join(f"{k} x{v}" for k, v in sorted(skipped.items())) or "no highway=* ways at all"
        raise ArtifactError(f"{path}: no drivable roads (ways tagged highway=one of {', '.join(DRIVABLE)}); "
                            f"found {found}")
    latlon = np.concatenate([np.array(r[3]) for r in raw])
    lo, hi = _box(path) or (latlon.min(0), latlon.max(0))
    if origin is None:
        origin = LocalFrame(float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2))
    else:
        check_origin(origin, lo, hi, f"{path}: origin")
    xy = np.split(origin.to_local(latlon[:, 0], latlon[:, 1]), np.cumsum([len(r[3]) for r in raw])[:-1])
    ways = [OsmWay(i, refs, tags, p) for (i, refs, tags, _), p in zip(raw, xy, strict=True)]
    return OsmRoads(path, origin, ways, skipped)


def _box(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """The (lat, lon) corners of the box an OSM file's header states, or None."""
    import osmium

    reader = osmium.io.Reader(str(path), osmium.osm.osm_entity_bits.NOTHING)
    try:
        box = reader.header().box()
    finally:
        reader.close()
    if not box.valid():
        return None
    return (np.array([box.bottom_left.lat, box.bottom_left.lon]), np.array([box.top_right.lat, box.top_right.lon]))


def _count(tags: dict[str, str], key: str) -> int | None:
    try:
        n = int(tags[key])
    except (KeyError, ValueError):
        return None
    return n if n > 0 else None


def way_lanes(tags: dict[str, str], lane_width: float | None = None) -> tuple[int, int, float]:
    """Lanes forward (along the way's node order), lanes backward, and the lane width [m] of a way's tags.

    Tags that do not parse fall back to the defaults: two lanes (one a one-way road), :data:`LANE_WIDTH`.
    """
    oneway = tags.get("oneway")
    implied = tags.get("highway") == "motorway" or tags.get("junction") == "roundabout"
    one = oneway in ("yes", "true", "1", "-1") or (implied and oneway != "no")
    total = _count(tags, "lanes")
    if one:
        fwd, bwd = total or 1, 0
        if oneway == "-1":
            fwd, bwd = 0, fwd
    else:
        fwd = _count(tags, "lanes:forward") or max(1, (total or 2) // 2)
        bwd = _count(tags, "lanes:backward") or max(1, (total or 2) - fwd)
    width = None
    try:
        width = float(tags.get("width", "").removesuffix("m").strip())
    except ValueError:
        pass
    if width is not None and width > 0:
        w = width / (fwd + bwd)
    else:
        w = lane_width or LANE_WIDTH.get(tags.get("highway", "").removesuffix("_link"), 3.0)
    return fwd, bwd, w


def intersection_name_of(node_id: int) -> str:
    """An OSM node's intersection name in the road network: its id."""
    return str(node_id)


def write_osm(path: str | os.PathLike, frame: LocalFrame, nodes: dict[int, np.ndarray],
              ways: list[tuple[int, list[int], dict[str, str]]]) -> None:
    """Write nodes (id -> world xy [m]) and ways (id, node ids, tags) as an OSM file, atomically."""
    import osmium

    path = Path(path)
    ids = list(nodes)
    lat, lon = frame.to_geodetic(np.array([nodes[i] for i in ids]))
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}{''.join(path.suffixes)}")
    try:
        with osmium.SimpleWriter(str(tmp), overwrite=True) as writer:
            for i, la, lo in zip(ids, lat, lon, strict=True):
                writer.add_node(osmium.osm.mutable.Node(id=i, location=(float(lo), float(la)), tags={}))
            for i, refs, tags in ways:
                writer.add_way(osmium.osm.mutable.Way(id=i, nodes=refs, tags=tags))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def town_osm(path: str | os.PathLike, config: TownConfig, frame: LocalFrame) -> dict[str, int]:
    """The reference town's roads as an OSM file, as a mapper would draw them: each row and each column of the
    grid is one residential way through its intersections, two lanes wide (``width`` tagged), and a footway
    crosses the town. Returns each intersection's OSM node id by its name (``"i,j"``)."""
    centres = intersection_centres(config)
    ids = {name: 1000 + k for k, name in enumerate(centres)}
    nodes = {ids[n]: xy for n, xy in centres.items()}
    tags = {"highway": "residential", "lanes": "2", "width": f"{2 * config.lane_width:g}"}
    g = config.grid
    ways = [(100 + j, [ids[intersection_name(i, j)] for i in range(g)], dict(tags)) for j in range(g)]
    ways += [(200 + i, [ids[intersection_name(i, j)] for j in range(g)], dict(tags)) for i in range(g)]
    nodes[1] = np.array([-0.5, -0.5])
    nodes[2] = np.array([(g - 1) * config.block + 0.5, (g - 1) * config.block + 0.5])
    ways.append((300, [1, 2], {"highway": "footway"}))
    write_osm(path, frame, nodes, ways)
    return ids
