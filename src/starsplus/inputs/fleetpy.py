"""FleetPy's network and request files, read as FleetPy writes them.

Network (``network.format = "fleetpy"``): the folder ``networks/<name>/`` (or its ``base/``)
holding ``base/nodes.csv`` (``node_index, is_stop_only, pos_x, pos_y``), ``base/edges.csv``
(``from_node, to_node, distance, travel_time``: metres and seconds) and, when the coordinates are
not WGS84, ``base/crs.info`` (one line, e.g. ``epsg:32632``); see FleetPy's
``documentation/data_specification/network.md``. ``pos_x`` / ``pos_y`` are transformed to lon /
lat with pyproj. The file's ``travel_time`` is used as it is (``network.weights = "auto"``).

Stop-only nodes (``is_stop_only = True``: FleetPy routes may start or end there but never pass
through) are honoured by default (``network.stop_only = "drop"``): they are left out of the
routing graph with their edges, so no route passes through them, and a request at one is placed
on the nearest routable node (its distance recorded as the snap distance). ``"route"`` keeps
them as ordinary nodes (routes may then pass through them, unlike in FleetPy).

Requests (``demand.format = "fleetpy"``): FleetPy's ``trips_*.csv`` (``request_id, rq_time, start,
end``, optional ``number_passenger``; ``rq_time`` in seconds, ``start`` / ``end`` node indices
of the network; ``documentation/data_specification/trips.md``). A request's node that is not in
the final network (a stop-only node, or one outside its largest strongly connected component) is
placed on the nearest network node by the coordinates of the FleetPy node table when one is
known (``demand.nodes``, by default the FleetPy network's own ``nodes.csv``), and is dropped as
``outside_network`` when farther than ``demand.max_snap_m`` or when no node table is known.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from starsplus.errors import StarsError
from starsplus.inputs import tlc
from starsplus.inputs.cleaning import _Cleaning
from starsplus.inputs.columns import crs_beside, field_columns, to_lonlat
from starsplus.inputs.netbuild import build_network
from starsplus.inputs.netfiles import (
    PathLike,
    _check_unique,
    _column,
    _existing,
    _map_edges,
    _read_csv,
)
from starsplus.inputs.snapping import snap_points
from starsplus.inputs.timewindow import TimeBound, _finish
from starsplus.types import Network, Requests

__all__ = [
    "EDGE_FIELDS",
    "NODE_FIELDS",
    "REQUEST_FIELDS",
    "fleetpy_base",
    "load_fleetpy_network",
    "load_fleetpy_requests",
    "read_fleetpy_nodes",
]

#: FleetPy's node, edge and request columns (the fields ``[network.columns]`` / ``[demand.columns]`` map)
NODE_FIELDS = ("node_index", "is_stop_only", "pos_x", "pos_y")
EDGE_FIELDS = ("from_node", "to_node", "distance", "travel_time")
REQUEST_FIELDS = ("request_id", "rq_time", "start", "end", "number_passenger")
_TRUE = {"true", "1", "yes", "t", "y"}


def fleetpy_base(path: PathLike) -> Path:
    """The folder holding ``nodes.csv`` and ``edges.csv``: ``path/base``, ``path`` itself, or the
    folder of a ``nodes.csv`` given as ``path``."""
    p = _existing(path, "FleetPy network folder")
    for cand in ((p / "base", p) if p.is_dir() else (p.parent,)):
        if (cand / "nodes.csv").is_file() and (cand / "edges.csv").is_file():
            return cand
    raise StarsError("not a FleetPy network: expected base/nodes.csv and base/edges.csv (or nodes.csv and "
                     "edges.csv) in this folder", source=str(p))


def _renamed(df: pd.DataFrame, columns: Mapping[str, str] | None, fields: tuple[str, ...], path: Path,
             key: str) -> pd.DataFrame:
    mapping = field_columns(columns and {k: v for k, v in columns.items() if k in fields}, fields, df.columns,
                            path, key)
    return df.rename(columns={v: k for k, v in mapping.items()})


def read_fleetpy_nodes(path: PathLike, *, crs: str | None = None, columns: Mapping[str, str] | None = None,
                       key: str = "network.columns") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A FleetPy ``nodes.csv``: node indices, lon, lat (WGS84 degrees) and the stop-only flags.

    ``crs`` (else ``crs.info`` beside the file, else WGS84) is the system of ``pos_x`` / ``pos_y``.
    """
    nf = _existing(path, "FleetPy nodes file")
    nd = _renamed(_read_csv(nf), columns, NODE_FIELDS, nf, key)
    missing = [c for c in ("node_index", "pos_x", "pos_y") if c not in nd.columns]
    if missing:
        raise StarsError(f"missing column(s) {', '.join(missing)} of FleetPy's nodes.csv; columns found: "
                         f"{', '.join(map(str, nd.columns))} (map yours with [network.columns])", source=str(nf))
    ids = _column(nd, "node_index", nf, 1, integer=True)
    x, y = _column(nd, "pos_x", nf, 1), _column(nd, "pos_y", nf, 1)
    system = crs or crs_beside(nf)
    lon, lat = to_lonlat(x, y, system, str(nf)) if system else (x, y)
    stop = (nd["is_stop_only"].astype(str).str.strip().str.lower().isin(_TRUE).to_numpy()
            if "is_stop_only" in nd.columns else np.zeros(ids.shape[0], dtype=bool))
    return ids, lon, lat, stop


def load_fleetpy_network(path: PathLike, *, stop_only: str = "drop", crs: str | None = None,
                         columns: Mapping[str, str] | None = None, name: str | None = None, **kw) -> Network:
    """Load a FleetPy network folder (see the module docstring).

    Parameters
    ----------
    path : path-like
        ``networks/<name>/``, its ``base/`` folder, or the ``nodes.csv`` in it.
    stop_only : {"drop", "route"}
        Stop-only nodes left out of routing (FleetPy's meaning) or routed through.
    crs : str, optional
        Coordinate system of ``pos_x`` / ``pos_y``; default: ``crs.info`` in the folder, else WGS84.
    columns : mapping, optional
        FleetPy field -> the files' column, for files with other column names.
    name : str, optional
        Network name; defaults to the network's folder name.
    **kw
        :func:`~starsplus.inputs.netbuild.build_network`'s options (``speed_mph``, ``weights``, ...).

    Returns
    -------
    Network
        Lengths from ``distance`` (m); the file's ``travel_time`` (s) as edge times unless
        ``weights = "speed"``.
    """
    if stop_only not in ("drop", "route"):
        raise StarsError(f"stop_only must be 'drop' or 'route', not {stop_only!r}", source="network.stop_only")
    base = fleetpy_base(path)
    nf, ef = base / "nodes.csv", base / "edges.csv"
    ids, lon, lat, stop = read_fleetpy_nodes(nf, crs=crs, columns=columns)
    _check_unique(ids, nf, lambda i: i + 2)
    ed = _renamed(_read_csv(ef), columns, EDGE_FIELDS, ef, "network.columns")
    missing = [c for c in ("from_node", "to_node", "distance") if c not in ed.columns]
    if missing:
        raise StarsError(f"missing column(s) {', '.join(missing)} of FleetPy's edges.csv; columns found: "
                         f"{', '.join(map(str, ed.columns))} (map yours with [network.columns])", source=str(ef))
    src = _map_edges(ids, _column(ed, "from_node", ef, 1, integer=True), ef, lambda i: i + 2, "from_node")
    dst = _map_edges(ids, _column(ed, "to_node", ef, 1, integer=True), ef, lambda i: i + 2, "to_node")
    length = _column(ed, "distance", ef, 1)
    times = (pd.to_numeric(ed["travel_time"], errors="coerce").to_numpy(dtype=np.float64)
             if "travel_time" in ed.columns else None)
    n_stop = int(stop.sum())
    if stop_only == "drop" and n_stop:
        keep_e = ~stop[src] & ~stop[dst]
        keep_n = ~stop
        new = np.cumsum(keep_n) - 1
        src, dst, length = new[src[keep_e]], new[dst[keep_e]], length[keep_e]
        times = times[keep_e] if times is not None else None
        ids, lon, lat = ids[keep_n], lon[keep_n], lat[keep_n]
    net_name = name or (base.parent.name if base.name == "base" else base.name)
    net = build_network(net_name, ids, lat, lon, src, dst, length, times, source_files=(str(nf), str(ef)), **kw)
    net.info.update(fleetpy_stop_only_nodes=n_stop, stop_only=stop_only,
                    crs=crs or crs_beside(nf) or "EPSG:4326")
    return net


def load_fleetpy_requests(path: PathLike, net: Network, *, nodes_path: PathLike | None = None,
                          crs: str | None = None, columns: Mapping[str, str] | None = None,
                          start: TimeBound = None, end: TimeBound = None, passengers: str = "one",
                          max_snap_m: float = 250.0) -> Requests:
    """Load a FleetPy request file (``trips_*.csv``) as requests on ``net``.

    Parameters
    ----------
    path : path-like
        Columns ``request_id``, ``rq_time`` (s), ``start``, ``end`` (FleetPy node indices),
        optional ``number_passenger``.
    net : Network
    nodes_path : path-like, optional
        The FleetPy ``nodes.csv`` the node indices refer to: nodes not in ``net`` are placed on
        the nearest node of ``net`` by their coordinates.
    crs : str, optional
        Coordinate system of that node table (default: its ``crs.info``, else WGS84).
    columns : mapping, optional
        Field -> the file's column (``demand.columns``).
    start, end : TimeBound
        Window in the file's seconds (numbers or clock times).
    passengers : {"one", "file"}
        Single riders (the paper) or the file's ``number_passenger`` (1 when absent).
    max_snap_m : float
        Metres; a node farther from ``net`` drops its request (``outside_network``).

    Returns
    -------
    Requests
        ``request_id`` from the file (else the row number).
    """
    p = _existing(path, "FleetPy request file")
    src = str(p)
    header = tlc.read_header(p)
    mapping = field_columns(columns, REQUEST_FIELDS, header, p, "demand.columns")
    wanted = {f: (tlc.normalise_header(mapping.get(f, f)),) for f in REQUEST_FIELDS}
    cols = tlc.find_columns(p, header, wanted, optional=("request_id", "number_passenger"),
                            what="FleetPy request layout", hint=" Map other names with [demand.columns].")
    frame = tlc.read_columns(p, list(dict.fromkeys(cols.values())))
    n = len(frame)
    if n == 0:
        raise StarsError("the file has a header but no data rows", source=src)
    clean = _Cleaning(n)
    t = tlc.numeric(frame[cols["rq_time"]])
    clean.drop("bad_datetime", ~np.isfinite(t))
    net_pos = pd.Index(np.asarray(net.node_ids, dtype=np.int64))
    table = None
    if nodes_path is not None:
        t_ids, t_lon, t_lat, _ = read_fleetpy_nodes(nodes_path, crs=crs)
        table = (pd.Index(t_ids), t_lon, t_lat)
    ends, snaps = {}, {}
    for k in ("start", "end"):
        ids = tlc.integer_column(frame[cols[k]], p, cols[k])
        pos = net_pos.get_indexer(ids).astype(np.int64)
        snap = np.where(pos >= 0, 0.0, np.inf)
        off = np.flatnonzero(pos < 0)
        if off.size and table is not None:
            at = table[0].get_indexer(ids[off])
            if (at < 0).any():
                r = int(off[np.flatnonzero(at < 0)[0]])
                raise tlc.row_error(p, r, cols[k], f"node {ids[r]} is not in the node table {nodes_path}")
            pos[off], snap[off] = snap_points(net, table[2][at], table[1][at])
        ends[k], snaps[k] = np.where(pos >= 0, pos, 0).astype(np.int32), snap
    clean.drop("outside_network", (snaps["start"] > max_snap_m) | (snaps["end"] > max_snap_m))
    pax = np.ones(n, dtype=np.int32)
    if passengers == "file" and "number_passenger" in cols:
        raw = tlc.integer_column(frame[cols["number_passenger"]], p, cols["number_passenger"])
        clean.drop("zero_passengers", raw < 1)
        pax = np.maximum(raw, 1).astype(np.int32)
    ids = (tlc.integer_column(frame[cols["request_id"]], p, cols["request_id"]) if "request_id" in cols
           else np.arange(n, dtype=np.int64))
    return _finish(source=src, source_files=(src,) + ((str(nodes_path),) if nodes_path else ()), cleaning=clean,
                   ids=ids, t_rel=np.where(clean.keep, t, np.nan), origin=ends["start"], destination=ends["end"],
                   passengers=pax, origin_snap_m=snaps["start"], destination_snap_m=snaps["end"], midnight=None,
                   start=start, end=end)
