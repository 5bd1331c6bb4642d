"""Offline OpenStreetMap reader: a raw ``.osm``, ``.osm.bz2`` or ``.osm.pbf`` file to a road graph.

:func:`read_osm` reads the ways of the file with pyosmium (the optional ``[osm]`` extra), keeps
those a car (``mode="drive"``) or a pedestrian (``mode="walk"``) may use, and returns an
:class:`OsmGraph` of NumPy arrays; :func:`load_osm` hands it to
:func:`~starsplus.inputs.netbuild.build_network` for the CSR :class:`~starsplus.types.Network`.

Way filters
-----------
Modelled on OSMnx's ``network_type`` filters (``osmnx._overpass._get_osm_filter``), written as
allow-lists of exact tag values rather than Overpass regular expressions, so that a value that
merely *contains* ``no`` or ``service`` is not dropped by accident.

``drive``
    ``highway`` in motorway, trunk, primary, secondary, tertiary (each with its ``_link``),
    unclassified, residential, living_street, road, service. Like OSMnx's ``drive_service``
    (OSMnx's plain ``drive`` drops every service road; a ride-pooling fleet picks up and drops
    off on them), except ways with ``service`` = parking_aisle, parking, driveway,
    emergency_access or private. Alleys stay (drivable, as in ``drive_service``).
``walk``
    ``highway`` in trunk, primary, secondary, tertiary (each with its ``_link``), unclassified,
    residential, living_street, road, service, track, pedestrian, footway, path, steps,
    bridleway, corridor, elevator, escalator -- what OSMnx's ``walk`` keeps. ``cycleway`` only
    with ``foot`` = yes, designated or permissive (OSMnx drops every cycleway). Never motorways.
    Ways with ``service=private`` are dropped, as in OSMnx.

Both modes drop ``area=yes`` (plazas drawn as polygons are not paths along their outline) and
ways whose access is ``no`` or ``private``. Access follows OSM's hierarchy rather than OSMnx's
separate tests: the most specific tag present decides -- drive: ``motorcar``, then
``motor_vehicle``, then ``vehicle``, then ``access``; walk: ``foot``, then ``access``. So
``access=private`` + ``foot=yes`` is walkable, and ``motor_vehicle=no`` + ``motorcar=yes`` is
drivable (OSMnx would drop both).

Directions
----------
Walk edges go both ways always (OSMnx's ``bidirectional`` networks). Drive, as OSMnx:
``oneway`` = yes, true or 1 is forward only, ``-1`` or ``reverse`` backward only; without an
``oneway`` tag, ``junction`` = roundabout or circular and ``highway=motorway`` are one-way
forward (implied, per the OSM wiki; an explicit ``oneway=no`` wins). ``oneway`` = reversible or
alternating (direction changes with time of day) gives both directions, as OSMnx does (they are
not in its one-way values). Any other value: both directions.

Simplification
--------------
As OSMnx's ``simplify_graph`` in spirit: graph nodes are the end points of kept ways and the
nodes used by two or more kept ways (or twice by one way); the shape nodes between them are
folded into the edge length (the haversine sum along the way's geometry). Where a way returns
to its start without another graph node in between (a closed way, a roundabout drawn alone),
its middle shape node is kept too, so the loop gives two edges instead of a self-loop that
:func:`build_network` would drop. Parallel edges may remain (``build_network`` keeps the
fastest). Ways referring to nodes missing from the file (a clipped extract) are split there.

Travel times
------------
Drive: edge length / ``maxspeed`` (``maxspeed:forward`` / ``maxspeed:backward`` per direction
when present) where the tag is a number: ``"50"`` (km/h), ``"50 km/h"``, ``"30 mph"``,
``"10 knots"``. Symbolic values (``"RU:urban"``, ``"walk"``, ``"none"``) and lists
(``"50;30"``) give NaN, as do ways without the tag. Walk: all NaN.

Output order is deterministic: nodes sorted by OSM id, edges by way id then position along the
way (forward edge before its reverse), so one extract gives byte-identical arrays from any of
its file formats.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from starsplus.errors import StarsError
from starsplus.geo import METRES_PER_MILE, haversine_m
from starsplus.inputs.netbuild import build_network
from starsplus.inputs.netfiles import PathLike
from starsplus.types import Network

if TYPE_CHECKING:
    from osmium.osm import TagList, Way

Mode = Literal["drive", "walk"]
MODES: tuple[Mode, ...] = ("drive", "walk")
#: file names pyosmium reads (it picks the parser from the suffix)
SUFFIXES = (".osm", ".osm.bz2", ".osm.gz", ".osm.pbf", ".pbf")
_LINKED = ("motorway", "trunk", "primary", "secondary", "tertiary")
DRIVE_HIGHWAYS = frozenset([*_LINKED, *(f"{h}_link" for h in _LINKED), "unclassified", "residential",
                            "living_street", "road", "service"])
WALK_HIGHWAYS = frozenset([*(h for h in DRIVE_HIGHWAYS if not h.startswith("motorway")), "track", "pedestrian",
                           "footway", "path", "steps", "bridleway", "corridor", "elevator", "escalator"])
#: walkable only when ``foot`` says so
WALK_IF_FOOT = frozenset(["cycleway"])
FOOT_ALLOWED = frozenset(["yes", "designated", "permissive"])
ACCESS_DENIED = frozenset(["no", "private"])
SERVICE_EXCLUDED: dict[str, frozenset[str]] = {
    "drive": frozenset(["parking_aisle", "parking", "driveway", "emergency_access", "private"]),
    "walk": frozenset(["private"])}
ACCESS_KEYS: dict[str, tuple[str, ...]] = {"drive": ("motorcar", "motor_vehicle", "vehicle", "access"),
                                           "walk": ("foot", "access")}
ONEWAY_FORWARD = frozenset(["yes", "true", "1"])
ONEWAY_BACKWARD = frozenset(["-1", "reverse"])
IMPLIED_ONEWAY_JUNCTIONS = frozenset(["roundabout", "circular"])
_SPEED = re.compile(r"(\d+(?:\.\d+)?)\s*(km/h|kmh|kph|mph|knots)?")
_UNIT_MPS = {None: 1 / 3.6, "km/h": 1 / 3.6, "kmh": 1 / 3.6, "kph": 1 / 3.6,
             "mph": METRES_PER_MILE / 3600.0, "knots": 1852.0 / 3600.0}


@dataclass(frozen=True)
class OsmGraph:
    """The simplified way graph of an OpenStreetMap file (before cleaning by ``build_network``).

    Attributes
    ----------
    node_ids : int64 array (n,)
        OSM node ids of the graph nodes, sorted.
    lat, lon : float64 arrays (n,)
        Node coordinates in WGS84 degrees.
    src, dst : int64 arrays (m,)
        Edge end points as positions 0..n-1 into the node arrays.
    length_m : float64 array (m,)
        Edge length in metres: the haversine sum along the way's geometry.
    edge_time_s : float64 array (m,)
        Travel time in seconds from the way's ``maxspeed`` (drive); NaN where unknown, all NaN
        for walk.
    highway : str array (m,)
        The ``highway`` tag of each edge's way.
    way_id : int64 array (m,)
        The OSM id of each edge's way.
    info : dict
        Counts: ``ways`` (all ways in the file), ``highway_ways``, ``ways_kept``,
        ``ways_kept_by_highway``, ``nodes``, ``edges``, ``oneway_edges``, ``loops_split``,
        ``missing_node_refs``, ``maxspeed_edges``; and ``path``, ``mode``.
    """

    node_ids: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    length_m: np.ndarray
    edge_time_s: np.ndarray
    highway: np.ndarray
    way_id: np.ndarray
    info: dict = field(default_factory=dict)


def maxspeed_mps(text: str | None) -> float:
    """Parse an OSM ``maxspeed`` value into metres per second.

    Parameters
    ----------
    text : str or None
        The tag value: a bare number is km/h; ``km/h``, ``kmh``, ``kph``, ``mph`` and ``knots``
        units are understood.

    Returns
    -------
    float
        The speed in m/s; NaN for a missing, symbolic (``"RU:urban"``, ``"walk"``, ``"none"``),
        multi-valued (``"50;30"``) or non-positive value.
    """
    match = _SPEED.fullmatch(text.strip().lower()) if text else None
    if match is None:
        return math.nan
    speed = float(match.group(1)) * _UNIT_MPS[match.group(2)]
    return speed if speed > 0 else math.nan


def _usable(tags: TagList, mode: Mode) -> bool:
    """Whether a way with these tags belongs to the ``mode`` network (see the module docstring)."""
    highway = tags.get("highway")
    if highway is None or tags.get("area") == "yes":
        return False
    foot_ok = mode == "walk" and highway in WALK_IF_FOOT and tags.get("foot") in FOOT_ALLOWED
    if highway not in (DRIVE_HIGHWAYS if mode == "drive" else WALK_HIGHWAYS) and not foot_ok:
        return False
    if tags.get("service") in SERVICE_EXCLUDED[mode]:
        return False
    # the most specific access tag present decides (OSM's access hierarchy)
    access = next((v for v in (tags.get(k) for k in ACCESS_KEYS[mode]) if v is not None), None)
    return access not in ACCESS_DENIED


def _direction(tags: TagList, mode: Mode) -> int:
    """+1 forward only, -1 backward only, 0 both ways (see the module docstring)."""
    if mode == "walk":
        return 0
    oneway = tags.get("oneway")
    if oneway in ONEWAY_FORWARD:
        return 1
    if oneway in ONEWAY_BACKWARD:
        return -1
    implied = tags.get("junction") in IMPLIED_ONEWAY_JUNCTIONS or tags.get("highway") == "motorway"
    return 1 if oneway is None and implied else 0


@dataclass
class _Way:
    way_id: int
    highway: str
    direction: int
    speed_fwd: float  # m/s, NaN when unknown
    speed_bwd: float
    refs: list[int]
    lat: list[float]
    lon: list[float]


def _suffix_ok(p: Path) -> bool:
    return any(p.name.lower().endswith(s) for s in SUFFIXES)


def _read_ways(p: Path, mode: Mode) -> tuple[list[_Way], dict[str, int]]:
    """Kept ways of ``p`` (sorted by id) and the file's way counts; raises StarsError on a bad file."""
    try:
        import osmium
    except ImportError:
        raise StarsError('reading OpenStreetMap files needs the optional extra: pip install "starsplus[osm]" '
                         '(pyosmium)', source=str(p)) from None

    ways: list[_Way] = []
    counts = {"ways": 0, "highway_ways": 0}

    class Handler(osmium.SimpleHandler):
        def way(self, w: Way) -> None:
            counts["ways"] += 1
            tags = w.tags
            highway = tags.get("highway")
            if highway is None:
                return
            counts["highway_ways"] += 1
            if not _usable(tags, mode):
                return
            refs, lat, lon = [], [], []
            for n in w.nodes:
                loc = n.location
                ok = loc.valid()  # False for a node missing from the file (clipped extracts)
                refs.append(n.ref)
                lat.append(loc.lat if ok else math.nan)
                lon.append(loc.lon if ok else math.nan)
            if mode == "drive":
                fwd, bwd = tags.get("maxspeed:forward"), tags.get("maxspeed:backward")
                speed = tags.get("maxspeed")
                speeds = maxspeed_mps(fwd or speed), maxspeed_mps(bwd or speed)
            else:
                speeds = math.nan, math.nan
            ways.append(_Way(w.id, highway, _direction(tags, mode), *speeds, refs, lat, lon))

    try:
        Handler().apply_file(str(p), locations=True)
    except RuntimeError as exc:  # libosmium's parse and decompression errors arrive as RuntimeError
        raise StarsError(f"cannot read OpenStreetMap data (damaged or truncated file?): {exc}",
                         source=str(p)) from None
    ways.sort(key=lambda w: w.way_id)  # files are usually sorted, but not always
    return ways, counts


def _pieces(ways: list[_Way]) -> tuple[list[tuple[_Way, int, int]], int]:
    """Split ways at nodes missing from the file and at repeated consecutive refs.

    Returns the ``(way, start, stop)`` index ranges of way nodes (at least two distinct
    consecutive nodes each, consecutive duplicates removed in place) and the number of
    missing node references.
    """
    pieces: list[tuple[_Way, int, int]] = []
    missing = 0
    for w in ways:
        # drop consecutive duplicate refs, as OSMnx does (they would give zero-length self-loops)
        keep = [i for i in range(len(w.refs)) if i == 0 or w.refs[i] != w.refs[i - 1]]
        w.refs, w.lat, w.lon = [w.refs[i] for i in keep], [w.lat[i] for i in keep], [w.lon[i] for i in keep]
        start = None
        for i, la in enumerate([*w.lat, math.nan]):
            if math.isnan(la):
                missing += i < len(w.lat)
                if start is not None and i - start >= 2:
                    pieces.append((w, start, i))
                start = None
            elif start is None:
                start = i
    return pieces, missing


def read_osm(path: PathLike, mode: Mode = "drive") -> OsmGraph:
    """Read an OpenStreetMap file into the simplified graph of its drivable or walkable ways.

    Parameters
    ----------
    path : path-like
        An ``.osm`` (XML), ``.osm.bz2``, ``.osm.gz`` or ``.osm.pbf`` file.
    mode : {"drive", "walk"}
        Which ways to keep and how to direct them (see the module docstring).

    Returns
    -------
    OsmGraph
        Graph nodes sorted by OSM id; edges in way-id order, lengths in metres, drive times in
        seconds where ``maxspeed`` parses (else NaN).

    Raises
    ------
    StarsError
        pyosmium missing; the file missing, of an unknown suffix or damaged; no usable way.
    """
    p = Path(path)
    where = str(p)
    if mode not in MODES:
        raise StarsError(f"mode must be 'drive' or 'walk', not {mode!r}", source="mode")
    if not p.is_file():
        raise StarsError("OpenStreetMap file does not exist", source=where)
    if not _suffix_ok(p):
        raise StarsError(f"unknown OpenStreetMap file suffix; expected one of {', '.join(SUFFIXES)}", source=where)
    ways, counts = _read_ways(p, mode)
    pieces, missing = _pieces(ways)
    if not pieces:
        what = "drivable" if mode == "drive" else "walkable"
        raise StarsError(f"the file has {counts['ways']} ways ({counts['highway_ways']} with a highway tag) but "
                         f"none is a {what} highway with two or more nodes in the file", source=where)

    uses: Counter[int] = Counter()
    graph_nodes: set[int] = set()
    for w, a, b in pieces:
        uses.update(w.refs[a:b])
        graph_nodes.update((w.refs[a], w.refs[b - 1]))
    graph_nodes.update(n for n, c in uses.items() if c >= 2)

    # segments between graph nodes: (piece, i, j) with node indices i < j into the way
    segments: list[tuple[_Way, int, int]] = []
    loops_split = 0
    for w, a, b in pieces:
        i = a
        for j in range(a + 1, b):
            if w.refs[j] not in graph_nodes:
                continue
            if w.refs[i] == w.refs[j]:
                # a loop with no graph node inside: keep its middle node (used by this way only,
                # so no other way's segments change) instead of a self-loop build_network drops
                k = (i + j) // 2
                graph_nodes.add(w.refs[k])
                segments += [(w, i, k), (w, k, j)]
                loops_split += 1
            else:
                segments.append((w, i, j))
            i = j

    node_ids = np.array(sorted(graph_nodes), dtype=np.int64)
    coord: dict[int, tuple[float, float]] = {}
    for w, a, b in pieces:
        for k in range(a, b):
            coord.setdefault(w.refs[k], (w.lat[k], w.lon[k]))
    lat = np.array([coord[int(n)][0] for n in node_ids], dtype=np.float64)
    lon = np.array([coord[int(n)][1] for n in node_ids], dtype=np.float64)

    # segment lengths: haversine steps of every segment laid end to end, summed per segment
    step_lat = [(w.lat[i:j], w.lat[i + 1:j + 1]) for w, i, j in segments]
    step_lon = [(w.lon[i:j], w.lon[i + 1:j + 1]) for w, i, j in segments]
    steps = haversine_m(np.concatenate([s[0] for s in step_lat]), np.concatenate([s[0] for s in step_lon]),
                        np.concatenate([s[1] for s in step_lat]), np.concatenate([s[1] for s in step_lon]))
    n_steps = np.array([j - i for _, i, j in segments], dtype=np.int64)
    seg_len = np.add.reduceat(steps, np.concatenate(([0], np.cumsum(n_steps)[:-1])))

    # one row per edge: (u, v, length, speed, way); a two-way segment gives its reverse next
    rows: list[tuple[int, int, float, float, _Way]] = []
    for (w, i, j), length in zip(segments, seg_len.tolist(), strict=True):
        if w.direction >= 0:
            rows.append((w.refs[i], w.refs[j], length, w.speed_fwd, w))
        if w.direction <= 0:
            rows.append((w.refs[j], w.refs[i], length, w.speed_bwd, w))
    u_ids, v_ids, lengths, speeds, seg_way = zip(*rows, strict=True)
    length_m = np.array(lengths, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        edge_time_s = length_m / np.array(speeds, dtype=np.float64)
    kept_ids = {w.way_id for w, _, _ in pieces}
    kept = Counter(w.highway for w in ways if w.way_id in kept_ids)
    info = {"path": where, "mode": mode, **counts, "ways_kept": sum(kept.values()),
            "ways_kept_by_highway": dict(sorted(kept.items(), key=lambda kv: (-kv[1], kv[0]))),
            "nodes": int(node_ids.shape[0]), "edges": int(length_m.shape[0]),
            "oneway_edges": sum(1 for w in seg_way if w.direction != 0), "loops_split": loops_split,
            "missing_node_refs": missing, "maxspeed_edges": int(np.isfinite(edge_time_s).sum())}
    return OsmGraph(node_ids=node_ids, lat=lat, lon=lon,
                    src=np.searchsorted(node_ids, np.array(u_ids, dtype=np.int64)),
                    dst=np.searchsorted(node_ids, np.array(v_ids, dtype=np.int64)),
                    length_m=length_m, edge_time_s=edge_time_s,
                    highway=np.array([w.highway for w in seg_way], dtype=str),
                    way_id=np.array([w.way_id for w in seg_way], dtype=np.int64), info=info)


def load_osm(path: PathLike, *, mode: Mode = "drive", name: str | None = None, **kw) -> Network:
    """Load an OpenStreetMap file as a :class:`~starsplus.types.Network`.

    Parameters
    ----------
    path : path-like
        An ``.osm``, ``.osm.bz2``, ``.osm.gz`` or ``.osm.pbf`` file.
    mode : {"drive", "walk"}
        Drivable or walkable ways (see the module docstring).
    name : str, optional
        Network name; defaults to the file name without suffixes.
    **kw
        :func:`~starsplus.inputs.netbuild.build_network` options: ``speed_mph`` (miles per
        hour), ``weights`` (``"speed"`` or ``"network"``: the ``maxspeed`` times in seconds,
        NaN where unknown), ``min_edge_time_s`` (s).

    Returns
    -------
    Network
        The largest strongly connected component; ``info`` holds ``build_network``'s counts
        and the reader's under ``"osm"`` (mode, ways kept by highway type, ...).
    """
    g = read_osm(path, mode)
    p = Path(path)
    net = build_network(name or p.name.split(".")[0], g.node_ids, g.lat, g.lon, g.src, g.dst, g.length_m,
                        g.edge_time_s, source_files=(str(p),), **kw)
    net.info.update({"mode": mode, "ways_kept_by_highway": g.info["ways_kept_by_highway"], "osm": g.info})
    return net
