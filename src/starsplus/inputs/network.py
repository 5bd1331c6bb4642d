"""Road-network loaders: every format ends as one :class:`~starsplus.types.Network` (CSR).

Formats
-------
``graphml``
    OSMnx GraphML (``.graphml`` or ``.graphml.gz``), parsed with ``xml.etree`` (no networkx).
    ``<key>`` declarations map key ids to attribute names; without them the raw key ids are
    the names. Coordinates: node ``lat``/``lon``, else ``y``/``x`` when they look like degrees.
    Edge ``length`` (m) is required; ``travel_time`` or ``time_mean`` (s) is used for
    ``weights="network"``. Parallel MultiDiGraph edges are reduced by :func:`build_network`.
``wallar``
    The directory of A. Wallar's Manhattan graph: ``points.csv.gz`` (``node_id,lat,lng``),
    ``edges.csv.gz`` (``edge_id,source,sink``), ``week|sat|sun.csv.gz`` (``edge_id,tt_h0..tt_h23``,
    seconds), all without header. Lengths are the haversine distance between the end points.
``dimacs``
    9th DIMACS challenge ``.gr`` (``p sp N M`` then ``a u v w``) and ``.co`` (``v id lon lat``,
    millionths of a degree), gzipped or not. In a distance file (``-d.``) ``w`` is in 0.1 m.
    In a time file (``-t.``) the unit of ``w`` is not stated: lengths then come from the
    coordinates (haversine) and the weights are taken as *relative* times, scaled so that the
    whole network's mean speed (total length / total time) equals ``speed_mph``.
``csv``
    ``nodes.csv`` (``node_id,lat,lon``, or ``node_id,x,y`` in the coordinate system ``crs``) and
    ``edges.csv`` (``source,target,length_m`` and an optional ``travel_time_s``), with header,
    plain or gzipped; ``columns`` maps these field names to a file's own column names.
``fleetpy``
    FleetPy's network folder (:mod:`starsplus.inputs.fleetpy`).
``osm``
    A raw OpenStreetMap file, ``.osm``, ``.osm.bz2`` or ``.osm.pbf`` (:mod:`starsplus.inputs.osm`;
    the optional extra ``starsplus[osm]``).

Edge times. A file's own times are used when it has them (``weights="auto"``; ``"network"``
requires them, ``"speed"`` ignores them for length / ``speed_mph``); missing, zero or negative
ones are replaced by length / ``speed_mph`` (``missing_times``), real sub-second ones are kept.

Every loader drops self-loops, keeps the fastest of parallel edges and keeps only the largest
strongly connected component (so every node can reach every other). Bad input raises
:class:`~starsplus.errors.StarsError` naming the file (and the line or edge at fault).
Keyword arguments ``**kw`` of the loaders go to :func:`build_network` (``speed_mph``,
``weights``, ``missing_times``, ``min_edge_time_s``).

Modules: this one holds the Wallar and CSV loaders, format detection and dispatch
(:func:`load_network`) and the network queries; the GraphML and DIMACS parsers are in
:mod:`starsplus.inputs.graphml` and :mod:`starsplus.inputs.dimacs`, the cleaning (:func:`build_network`) in
:mod:`starsplus.inputs.netbuild`, the shared file helpers in :mod:`starsplus.inputs.netfiles`. Every loader
is importable from here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from starsplus.errors import StarsError
from starsplus.geo import haversine_m
from starsplus.inputs.columns import crs_beside, field_columns, to_lonlat
from starsplus.inputs.dimacs import load_dimacs
from starsplus.inputs.graphml import load_graphml
from starsplus.inputs.netbuild import build_network
from starsplus.inputs.netfiles import (
    PathLike,
    _check_unique,
    _column,
    _existing,
    _find,
    _map_edges,
    _need,
    _positions,
    _read_csv,
)
from starsplus.types import Network

FORMATS = ("auto", "graphml", "wallar", "dimacs", "csv", "fleetpy", "osm")
#: the fields of the csv layout (what ``columns`` maps)
CSV_NODE_FIELDS = ("node_id", "lat", "lon", "x", "y")
CSV_EDGE_FIELDS = ("source", "target", "length_m", "travel_time_s")
WALLAR_DAYS = ("week", "sat", "sun")

__all__ = [
    "FORMATS",
    "WALLAR_DAYS",
    "PathLike",
    "build_network",
    "detect_format",
    "edge_index",
    "load_csv_network",
    "load_dimacs",
    "load_graphml",
    "load_network",
    "load_wallar",
]


# ----------------------------------------------------------------------------- Wallar CSV graph

def load_wallar(path_dir: PathLike, *, day: str = "sun", hour: int = 8, name: str | None = None,
                **kw) -> Network:
    """Load the Wallar Manhattan graph directory (``points``, ``edges``, ``week|sat|sun``).

    Parameters
    ----------
    path_dir : path-like
        Directory holding ``points.csv[.gz]``, ``edges.csv[.gz]`` and the day files.
    day : {"week", "sat", "sun"}
        Travel-time file used when ``weights="network"``.
    hour : int
        Hour of day 0..23, selecting column ``tt_h<hour>`` (seconds) of the day file.
    name : str, optional
        Network name; defaults to the directory name.

    Returns
    -------
    Network
        Lengths are the haversine distances (m) between the end points.
    """
    d = _existing(path_dir, "network directory")
    if day not in WALLAR_DAYS:
        raise StarsError(f"day must be one of {WALLAR_DAYS}, not {day!r}", source="day")
    if not (isinstance(hour, (int, np.integer)) and 0 <= hour <= 23):
        raise StarsError(f"hour must be an integer 0..23, not {hour!r}", source="hour")
    files: dict[str, Path] = {}
    for stem in ("points", "edges") + ((day,) if kw.get("weights", "auto") != "speed" else ()):
        found = _find(d, stem)
        if found is None and stem == day and kw.get("weights", "auto") == "auto":
            continue  # no time table: length / speed
        if found is None:
            raise StarsError(f"missing {stem}.csv.gz (or {stem}.csv)", source=str(d))
        files[stem] = found
    pf, ef = files["points"], files["edges"]
    pts, ed = _read_csv(pf, header=None), _read_csv(ef, header=None)
    _need(pts, range(3), pf)
    _need(ed, range(3), ef)
    node_ids = _column(pts, 0, pf, 0, integer=True)
    _check_unique(node_ids, pf, lambda i: i + 1)
    lat, lon = _column(pts, 1, pf, 0), _column(pts, 2, pf, 0)
    edge_ids = _column(ed, 0, ef, 0, integer=True)
    src = _map_edges(node_ids, _column(ed, 1, ef, 0, integer=True), ef, lambda i: i + 1, "source")
    dst = _map_edges(node_ids, _column(ed, 2, ef, 0, integer=True), ef, lambda i: i + 1, "sink")
    times = None
    if day in files:
        tt = _read_csv(files[day], header=None)
        _need(tt, range(25), files[day])
        pos = _positions(_column(tt, 0, files[day], 0, integer=True), edge_ids)
        if (pos < 0).any():
            i = int(np.flatnonzero(pos < 0)[0])
            raise StarsError(f"edge id {int(edge_ids[i])} (line {i + 1} of {ef.name}) has no travel times",
                             source=str(files[day]))
        times = _column(tt, hour + 1, files[day], 0)[pos]
    net = build_network(name or d.resolve().name, node_ids, lat, lon, src, dst,
                        haversine_m(lat[src], lon[src], lat[dst], lon[dst]), times,
                        source_files=tuple(str(f) for f in files.values()), **kw)
    net.info.update(day=day, hour=int(hour))
    return net


# ----------------------------------------------------------------------------- plain CSV

def load_csv_network(path_or_dir: PathLike, *, nodes: PathLike | None = None, edges: PathLike | None = None,
                     name: str | None = None, columns: Mapping[str, str] | None = None, crs: str | None = None,
                     **kw) -> Network:
    """Load a ``nodes.csv`` / ``edges.csv`` pair (with header; plain or gzipped).

    Parameters
    ----------
    path_or_dir : path-like
        A directory holding ``nodes.csv[.gz]`` and ``edges.csv[.gz]``, or the nodes file
        (the edges file then defaults to its sibling ``edges.csv[.gz]``).
    nodes, edges : path-like, optional
        Explicit files; relative paths are taken from the directory.
    name : str, optional
        Network name; defaults to the directory name.
    columns : mapping, optional
        Field (``node_id``, ``lat``, ``lon``, ``x``, ``y``, ``source``, ``target``, ``length_m``,
        ``travel_time_s``) -> the files' own column name.
    crs : str, optional
        Coordinate system of the node coordinates (anything pyproj reads); default: a ``.prj``
        beside the nodes file or a ``crs.info`` in its folder, else WGS84. In a projected system
        the columns are ``x`` / ``y`` (``lon`` / ``lat`` are taken as x / y when those are absent).

    Returns
    -------
    Network
        Nodes from columns ``node_id, lat, lon`` (degrees); edges from ``source, target,
        length_m`` (m) and the optional ``travel_time_s`` (s, used unless ``weights="speed"``).
    """
    base = _existing(path_or_dir, "network path")
    d = base if base.is_dir() else base.parent
    nodes = base if nodes is None and not base.is_dir() else nodes
    nf, ef = (_existing(d / given if given is not None else (_find(d, stem) or d / f"{stem}.csv"))
              for given, stem in ((nodes, "nodes"), (edges, "edges")))
    nd, ed = _read_csv(nf), _read_csv(ef)
    cols = columns or {}
    nmap = field_columns({k: v for k, v in cols.items() if k not in CSV_EDGE_FIELDS}, CSV_NODE_FIELDS + CSV_EDGE_FIELDS,
                         nd.columns, nf, "network.columns")
    emap = field_columns({k: v for k, v in cols.items() if k in CSV_EDGE_FIELDS}, CSV_EDGE_FIELDS, ed.columns, ef,
                         "network.columns")
    nd = nd.rename(columns={v: k for k, v in nmap.items()})
    ed = ed.rename(columns={v: k for k, v in emap.items()})
    system = crs or crs_beside(nf)
    if not system and {"x", "y"} <= set(nd.columns) and not {"lat", "lon"} & set(nd.columns):
        raise StarsError("node columns x, y (projected coordinates) but no coordinate system: set network.crs "
                         "(e.g. \"EPSG:32632\"), or put a .prj or crs.info file beside the file", source=str(nf))
    xy = ("x", "y") if system and {"x", "y"} <= set(nd.columns) else ("lon", "lat")
    _need(nd, ("node_id",) + xy[::-1], nf)
    _need(ed, ("source", "target", "length_m"), ef)
    node_ids = _column(nd, "node_id", nf, 1, integer=True)
    if node_ids.shape[0] == 0:
        raise StarsError("no node rows (a header only)", source=str(nf))
    _check_unique(node_ids, nf, lambda i: i + 2)
    lon, lat = _column(nd, xy[0], nf, 1), _column(nd, xy[1], nf, 1)
    if system:
        lon, lat = to_lonlat(lon, lat, system, str(nf))
    src = _map_edges(node_ids, _column(ed, "source", ef, 1, integer=True), ef, lambda i: i + 2, "source")
    dst = _map_edges(node_ids, _column(ed, "target", ef, 1, integer=True), ef, lambda i: i + 2, "target")
    times = None
    if kw.get("weights", "auto") != "speed" and "travel_time_s" in ed.columns:
        times = pd.to_numeric(ed["travel_time_s"], errors="coerce").to_numpy(dtype=np.float64)  # NaN: replaced
    net = build_network(name or d.resolve().name, node_ids, lat, lon, src, dst, _column(ed, "length_m", ef, 1),
                        times, source_files=(str(nf), str(ef)), **kw)
    net.info["crs"] = system or "EPSG:4326"
    return net


# ----------------------------------------------------------------------------- dispatch and queries

def detect_format(path: PathLike) -> str:
    """Guess the format of ``path``: ``"graphml"``, ``"wallar"``, ``"dimacs"`` or ``"csv"``."""
    p = _existing(path, "network path")
    if p.is_dir():
        if (p / "base" / "nodes.csv").is_file() or ((p / "nodes.csv").is_file() and p.name == "base"):
            return "fleetpy"
        if _find(p, "edges") and (_find(p, "points") or _find(p, "nodes")):
            return "wallar" if _find(p, "points") else "csv"
        raise StarsError(f"cannot tell the network format of this directory: expected points.csv.gz + "
                         f"edges.csv.gz (wallar) or nodes.csv + edges.csv (csv); found "
                         f"{sorted(f.name for f in p.iterdir())[:10]}", source=str(p))
    low = p.name.lower()
    for suffixes, fmt in (((".graphml", ".graphml.gz"), "graphml"), ((".gr", ".gr.gz"), "dimacs"),
                          ((".csv", ".csv.gz"), "csv"), ((".osm", ".osm.bz2", ".osm.gz", ".osm.pbf", ".pbf"), "osm")):
        if low.endswith(suffixes):
            return fmt
    raise StarsError("cannot tell the network format from the file name (expected .graphml[.gz], "
                     ".gr[.gz], a nodes .csv, .osm[.bz2] / .osm.pbf or a directory)", source=str(p))


def load_network(path: PathLike, format: str = "auto", *, speed_mph: float = 17.5, weights: str = "auto",
                 day: str = "sun", hour: int = 8, missing_times: str = "speed", min_edge_time_s: float = 0.0,
                 columns: Mapping[str, str] | None = None, crs: str | None = None, stop_only: str = "drop",
                 osm_mode: str = "drive") -> Network:
    """Load a road network in any supported format.

    Parameters
    ----------
    path : path-like
        File or directory (see the module docstring).
    format : {"auto", "graphml", "wallar", "dimacs", "csv", "fleetpy", "osm"}
        ``"auto"`` detects it from the path (:func:`detect_format`).
    speed_mph, weights, missing_times, min_edge_time_s
        As for :func:`build_network`.
    day, hour
        As for :func:`load_wallar`.
    columns, crs
        The csv and FleetPy layouts: field -> column mapping and the coordinate system.
    stop_only
        FleetPy's stop-only nodes (:func:`~starsplus.inputs.fleetpy.load_fleetpy_network`).
    osm_mode : {"drive", "walk"}
        OpenStreetMap: the driving or the walking network (:func:`~starsplus.inputs.osm.load_osm`).

    Returns
    -------
    Network
    """
    if format not in FORMATS:
        raise StarsError(f"network format must be one of {FORMATS}, not {format!r}", source="format")
    _existing(path, "network path")
    fmt = detect_format(path) if format == "auto" else format
    kw: dict[str, Any] = {"speed_mph": speed_mph, "weights": weights, "missing_times": missing_times,
                          "min_edge_time_s": min_edge_time_s}
    if (columns or crs) and fmt not in ("csv", "fleetpy"):
        raise StarsError(f"network.columns and network.crs apply to the csv and fleetpy layouts, not {fmt!r} "
                         "(its files name their columns and coordinates)", source=str(path))
    if fmt == "wallar":
        return load_wallar(path, day=day, hour=hour, **kw)
    if fmt == "csv":
        return load_csv_network(path, columns=columns, crs=crs, **kw)
    if fmt == "fleetpy":
        from starsplus.inputs.fleetpy import load_fleetpy_network

        return load_fleetpy_network(path, stop_only=stop_only, columns=columns, crs=crs, **kw)
    if fmt == "osm":
        from starsplus.inputs.osm import load_osm

        return load_osm(path, mode="walk" if osm_mode == "walk" else "drive", **kw)
    loaders: dict[str, Callable[..., Network]] = {"graphml": load_graphml, "dimacs": load_dimacs}
    return loaders[fmt](path, **kw)


def edge_index(net: Network, u: int, v: int) -> int:
    """Index of edge ``u -> v`` (internal ids) in the CSR arrays, or -1 if there is none."""
    lo, hi = int(net.indptr[u]), int(net.indptr[u + 1])
    k = lo + int(np.searchsorted(net.indices[lo:hi], v))
    return k if k < hi and int(net.indices[k]) == v else -1
