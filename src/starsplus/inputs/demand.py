"""Ride requests from trip files: raw TLC records, node-based trip tables and our own table.

Every loader returns :class:`~starsplus.types.Requests` sorted stably by (time, id), with times
in seconds since the scenario start and places snapped to internal node ids of a
:class:`~starsplus.types.Network`.

Cleaning (as in the paper). Each dropped row is counted under exactly one reason, the first
that applies, in the order of :data:`REASONS`; rows that pass cleaning but fall outside the
time window are counted as ``outside_time_window``. So ``input_rows`` equals the sum of the
reason counts plus ``outside_time_window`` plus ``kept``.

Time window. ``start``/``end`` select ``[start, end)``. A bound is an ISO date-time
(``"2013-09-01T08:00:00"``), a clock time (``"08:00"``, ``"08:00:00"``, hours may exceed 23)
relative to the reference midnight (the midnight of the day of the first record that passed
cleaning), or a number of seconds after that midnight. Time 0 is ``start`` when given, else
the reference midnight.

Snapping. Points go to the nearest node by Euclidean distance in the network's local
projection (:meth:`Network.projected`, metres), with :class:`scipy.spatial.cKDTree`.

Modules: the loaders are here; the drop reasons and their counts are in
:mod:`starsplus.inputs.cleaning`, the snapping in :mod:`starsplus.inputs.snapping`, the time-window bounds
and the final windowing step in :mod:`starsplus.inputs.timewindow`. :data:`REASONS`,
:data:`TimeBound` and :func:`snap_points` are importable from here.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable, Mapping
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from starsplus.errors import StarsError
from starsplus.inputs import tlc
from starsplus.inputs.cleaning import REASONS, _Cleaning
from starsplus.inputs.snapping import _snap_pairs, snap_points
from starsplus.inputs.timewindow import TimeBound, _finish
from starsplus.types import Network, Requests

__all__ = [
    "REASONS",
    "PathType",
    "TimeBound",
    "load_demand",
    "load_node_trips",
    "load_request_table",
    "load_tlc",
    "snap_points",
]

PathType = str | PathLike

_DAY_NS = 86_400 * 1_000_000_000
_DATE_IN_NAME = re.compile(r"(\d{4}-\d{2}-\d{2})")
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "seconds": 1.0, "min": 60.0, "minutes": 60.0, "h": 3600.0, "hours": 3600.0}


def _check_passengers(passengers: str, source: str) -> None:
    if passengers not in ("one", "file"):
        raise StarsError(f"passengers must be 'one' or 'file', got {passengers!r}", source=source)


def load_tlc(
    path: PathType,
    net: Network,
    *,
    start: TimeBound = None,
    end: TimeBound = None,
    passengers: str = "one",
    max_snap_m: float = 250.0,
    max_duration_s: float = 4 * 3600,
    max_speed_mps: float = 50.0,
    seed: int = 0,
    columns: Mapping[str, str] | None = None,
    crs: str | None = None,
) -> Requests:
    """Load raw NYC TLC trip records (yellow 2009-2016, 2013 FOIL, green) as requests.

    Parameters
    ----------
    path : str or path
        CSV (optionally compressed, e.g. ``.csv.gz``) or Parquet file in any schema of
        :mod:`starsplus.inputs.tlc`. Only the needed columns are read.
    net : Network
        Pickups and dropoffs are snapped onto its nodes.
    start, end : TimeBound
        Time window ``[start, end)`` (see the module docstring); t = 0 is ``start`` when given,
        else midnight of the day of the earliest pickup that passed cleaning.
    passengers : {"one", "file"}
        ``"one"`` (as in the paper) makes every group a single rider; ``"file"`` keeps the
        file's ``passenger_count``.
    max_snap_m : float
        Metres; rows whose pickup or dropoff lies farther from the nearest node are dropped.
    max_duration_s : float
        Seconds; longer trips (and 0 s trips) are dropped. Needs a dropoff time column.
    max_speed_mps : float
        Metres per second; trips whose great-circle distance / duration exceeds it are dropped.
    seed : int
        Unused (TLC times are to the second; nothing is randomised). Kept for a uniform signature.
    columns : mapping, optional
        Field (``pickup_datetime``, ``dropoff_datetime``, ``passenger_count``, ``pickup_lon``,
        ``pickup_lat``, ``dropoff_lon``, ``dropoff_lat``) -> the file's own column name.
    crs : str, optional
        Coordinate system of the coordinates (anything pyproj reads); default WGS84 lon / lat.

    Returns
    -------
    Requests
        ``request_id`` is the 0-based data row number; ``cleaning`` has the per-reason counts.

    Raises
    ------
    StarsError
        For a missing or unreadable file, an unrecognised schema, or an empty result.
    """
    p = Path(path)
    src = str(p)
    _check_passengers(passengers, src)
    max_snap_m = tlc.positive(max_snap_m, "max_snap_m", src)
    max_duration_s = tlc.positive(max_duration_s, "max_duration_s", src)
    max_speed_mps = tlc.positive(max_speed_mps, "max_speed_mps", src)
    frame, _schema = tlc.read_tlc(p, columns)
    if passengers == "file" and "passenger_count" not in frame:
        raise StarsError("passengers='file' but the file has no passenger_count column", source=src)
    n = len(frame)
    if n == 0:
        raise StarsError("the file has a header but no data rows", source=src)
    rows = tlc.tlc_rows(frame, max_duration_s=max_duration_s, max_speed_mps=max_speed_mps, crs=crs, source=src)
    clean = _Cleaning(n)
    for reason, bad in rows.checks:
        clean.drop(reason, bad)
    pick_ns = rows.pickup_ns
    ends = (rows.pickup_lat, rows.pickup_lon, rows.dropoff_lat, rows.dropoff_lon)
    origin, dest, o_snap, d_snap = _snap_pairs(net, *ends, clean.keep)
    clean.drop("outside_network", (o_snap > max_snap_m) | (d_snap > max_snap_m))

    midnight = None
    t_rel = np.full(n, np.nan)
    if clean.keep.any():
        mid_ns = int(pick_ns[clean.keep].min()) // _DAY_NS * _DAY_NS
        midnight = pd.Timestamp(mid_ns, unit="ns")
        t_rel[clean.keep] = (pick_ns[clean.keep] - mid_ns) / 1e9
    pax = np.ones(n, dtype=np.int32)
    if passengers == "file" and rows.passenger_count is not None:  # the column was checked above
        pax[clean.keep] = rows.passenger_count[clean.keep].astype(np.int32)
    return _finish(
        source=src,
        source_files=(src,),
        cleaning=clean,
        ids=np.arange(n, dtype=np.int64),
        t_rel=t_rel,
        origin=origin,
        destination=dest,
        passengers=pax,
        origin_snap_m=o_snap,
        destination_snap_m=d_snap,
        midnight=midnight,
        start=start,
        end=end,
    )


def load_node_trips(
    path: PathType,
    nodes_path: PathType,
    net: Network,
    *,
    time_unit: str = "min",
    start: TimeBound = None,
    end: TimeBound = None,
    time_jitter_s: float = 0.0,
    seed: int = 0,
    max_snap_m: float = 250.0,
    date: str | None = None,
    columns: Mapping[str, str] | None = None,
) -> Requests:
    """Load a trip table whose places are node names of a separate nodes file.

    Made for the ENGRI 1101 day ``2013-09-01_trip_data_manhattan.csv`` (columns ``id,
    medallion, start_node, end_node, start_time, trip_time``) with ``nyc_nodes_manhattan.csv``
    (columns ``,name,lon,lat,x,y``). Node names map to lon/lat, which are snapped onto ``net``.

    Parameters
    ----------
    path : str or path
        Trips: ``start_node``/``end_node`` (or ``origin_node``/``destination_node``) and
        ``start_time`` (time after midnight in ``time_unit``); optional ``id``.
    nodes_path : str or path
        Nodes: ``name`` (else the first column), ``lon``, ``lat`` (WGS84 degrees).
    net : Network
    time_unit : {"s", "min", "h"}
        Unit of ``start_time``.
    start, end : TimeBound
        Time window; ISO date-times need a known date (``date`` or a ``YYYY-MM-DD`` in the file name).
    time_jitter_s : float
        Seconds; adds ``numpy.random.default_rng(seed).uniform(0, time_jitter_s)`` to every row's
        time (drawn in file row order, before the window), spreading whole-minute times.
    seed : int
    max_snap_m : float
        Metres; trips with an end whose node lies farther from ``net`` are dropped (``outside_network``).
    date : str, optional
        Day of the trips (``"2013-09-01"``); default: the first ``YYYY-MM-DD`` in the file name.
    columns : mapping, optional
        Field -> the files' own column name: ``origin``, ``destination``, ``time``, ``id`` of the
        trips, ``name``, ``lon``, ``lat`` of the nodes.

    Returns
    -------
    Requests
        ``request_id`` is the ``id`` column when present, else the 0-based row number;
        passengers are all 1. Non-numeric or negative times count as ``bad_datetime``.

    Raises
    ------
    StarsError
        For missing files or columns, an unknown node name (naming file, row and value), or an empty result.
    """
    p, q = Path(path), Path(nodes_path)
    src = str(p)
    unit_s = _TIME_UNITS.get(str(time_unit).strip().lower())
    if unit_s is None:
        raise StarsError(f"time_unit must be one of {sorted(_TIME_UNITS)}, got {time_unit!r}", source=src)
    max_snap_m = tlc.positive(max_snap_m, "max_snap_m", src)
    try:
        jitter = float(time_jitter_s)
    except (TypeError, ValueError):
        jitter = float("nan")
    if not jitter >= 0:
        raise StarsError(f"time_jitter_s must be >= 0, got {time_jitter_s!r}", source=src)
    midnight = None
    day = date if date is not None else (m.group(1) if (m := _DATE_IN_NAME.search(p.name)) else None)
    if day is not None:
        try:
            midnight = pd.Timestamp(str(day)).normalize()
        except (ValueError, TypeError):
            raise StarsError(f"date={day!r} is not a date (expected YYYY-MM-DD)", source=src) from None

    trip_fields = {
        "origin": ("start_node", "origin_node", "pickup_node", "origin"),
        "destination": ("end_node", "destination_node", "dropoff_node", "destination"),
        "time": ("start_time", "request_time", "pickup_time", "time"),
        "id": ("id", "request_id", "trip_id"),
    }
    node_fields = {"name": ("name", "node", "node_id", "id"), "lon": ("lon", "lng", "longitude"),
                   "lat": ("lat", "latitude")}
    every = tuple(trip_fields) + tuple(node_fields)
    header = tlc.read_header(p)
    cols = tlc.find_columns(p, header, tlc.mapped(trip_fields, columns, header, p, fields=every), optional=("id",))
    trips = tlc.read_columns(p, list(dict.fromkeys(cols.values())))
    nheader = tlc.read_header(q)
    ncols = tlc.find_columns(q, nheader, tlc.mapped(node_fields, columns, nheader, q, fields=every),
                             optional=("name",))
    ncols.setdefault("name", nheader[0])
    nodes = tlc.read_columns(q, list(dict.fromkeys(ncols.values())))
    n = len(trips)
    if n == 0:
        raise StarsError("the file has a header but no data rows", source=src)

    node_idx = {
        k: tlc.lookup(nodes[ncols["name"]], trips[cols[k]], p, cols[k], f"the nodes file {q}", keys_path=q)
        for k in ("origin", "destination")
    }

    clean = _Cleaning(n)
    tval = tlc.numeric(trips[cols["time"]])
    clean.drop("bad_datetime", ~(tval >= 0))
    nlon, nlat = tlc.numeric(nodes[ncols["lon"]]), tlc.numeric(nodes[ncols["lat"]])
    node_ok = (np.abs(nlon) <= 180.0) & (np.abs(nlat) <= 90.0)  # NaN, inf and off the globe: missing
    clean.drop("missing_coordinates", ~node_ok[node_idx["origin"]] | ~node_ok[node_idx["destination"]])
    clean.drop(
        "zero_coordinates",
        ((nlon == 0) | (nlat == 0))[node_idx["origin"]] | ((nlon == 0) | (nlat == 0))[node_idx["destination"]],
    )
    snapped = np.full(len(nodes), -1, dtype=np.int32)
    snap_m = np.full(len(nodes), np.inf)
    if node_ok.any():
        snapped[node_ok], snap_m[node_ok] = snap_points(net, nlat[node_ok], nlon[node_ok])
    o_snap, d_snap = snap_m[node_idx["origin"]], snap_m[node_idx["destination"]]
    clean.drop("outside_network", (o_snap > max_snap_m) | (d_snap > max_snap_m))

    t_input = np.where(clean.keep, tval, np.nan) * unit_s
    t_rel = t_input
    if jitter > 0:
        t_rel = t_input + np.random.default_rng(seed).uniform(0.0, jitter, n)
    ids = tlc.integer_column(trips[cols["id"]], p, cols["id"]) if "id" in cols else np.arange(n, dtype=np.int64)
    return _finish(
        source=src,
        source_files=(src, str(q)),
        cleaning=clean,
        ids=ids,
        t_rel=t_rel,
        origin=snapped[node_idx["origin"]],
        destination=snapped[node_idx["destination"]],
        passengers=np.ones(n, dtype=np.int32),
        origin_snap_m=o_snap,
        destination_snap_m=d_snap,
        midnight=midnight,
        start=start,
        end=end,
        t_input=t_input,
    )


def load_request_table(
    path: PathType,
    net: Network,
    *,
    start: TimeBound = None,
    end: TimeBound = None,
    passengers: str = "file",
    columns: Mapping[str, str] | None = None,
) -> Requests:
    """Load our canonical request table (CSV or Parquet).

    Parameters
    ----------
    path : str or path
        Columns ``request_time_s`` (seconds), ``origin_node``, ``destination_node`` (the
        network's original node ids, ``net.node_ids``), optional ``passengers`` and ``request_id``.
    net : Network
    start, end : TimeBound
        Window in the table's own seconds (numbers or clock times; the table has no dates).
    passengers : {"file", "one"}
        Use the ``passengers`` column (1 when absent), or make every group a single rider.
    columns : mapping, optional
        Column name -> the file's own: ``request_time_s``, ``origin_node``, ``destination_node``,
        ``passengers``, ``request_id``.

    Returns
    -------
    Requests
        Snap distances are 0 (places are nodes already); nothing is cleaned away.

    Raises
    ------
    StarsError
        For a missing column, a non-numeric time, a group size below 1, or a node id not in
        ``net`` (each naming the row).
    """
    p = Path(path)
    src = str(p)
    _check_passengers(passengers, src)
    header = tlc.read_header(p)
    names = {"time": "request_time_s", "origin": "origin_node", "destination": "destination_node",
             "passengers": "passengers", "id": "request_id"}
    by_name = {names[k]: v for k, v in (columns or {}).items() if k in names}  # tolerate the internal names
    by_name.update({k: v for k, v in (columns or {}).items() if k not in names})
    wanted = tlc.mapped({v: (v,) for v in names.values()}, by_name, header, p)
    cols = tlc.find_columns(p, header, {k: wanted[v] for k, v in names.items()}, optional=("passengers", "id"))
    frame = tlc.read_columns(p, list(cols.values()))
    n = len(frame)
    if n == 0:
        raise StarsError("the file has a header but no data rows", source=src)
    t = tlc.numeric(frame[cols["time"]])
    if not np.isfinite(t).all():
        r = int(np.flatnonzero(~np.isfinite(t))[0])
        raise tlc.row_error(p, r, cols["time"], f"{frame[cols['time']].iloc[r]!r} is not a number of seconds")
    node_ids = pd.Series(np.asarray(net.node_ids, dtype=np.int64))
    ends = {
        k: tlc.lookup(
            node_ids, pd.Series(tlc.integer_column(frame[cols[k]], p, cols[k])), p, cols[k], f"network {net.name!r}"
        )
        for k in ("origin", "destination")
    }
    pax = np.ones(n, dtype=np.int32)
    if "passengers" in cols and passengers == "file":
        pax_raw = tlc.integer_column(frame[cols["passengers"]], p, cols["passengers"])
        if (pax_raw < 1).any():
            r = int(np.flatnonzero(pax_raw < 1)[0])
            raise tlc.row_error(p, r, cols["passengers"], f"group size {pax_raw[r]} < 1")
        pax = pax_raw.astype(np.int32)
    ids = tlc.integer_column(frame[cols["id"]], p, cols["id"]) if "id" in cols else np.arange(n, dtype=np.int64)
    zeros = np.zeros(n)
    return _finish(
        source=src,
        source_files=(src,),
        cleaning=_Cleaning(n),
        ids=ids,
        t_rel=t,
        origin=ends["origin"],
        destination=ends["destination"],
        passengers=pax,
        origin_snap_m=zeros,
        destination_snap_m=zeros,
        midnight=None,
        start=start,
        end=end,
    )


def _fleetpy(path: PathType, net: Network, **kw: Any) -> Requests:
    from starsplus.inputs.fleetpy import load_fleetpy_requests

    return load_fleetpy_requests(path, net, **kw)


_LOADERS: dict[str, Callable[..., Requests]] = {"tlc": load_tlc, "nodes": load_node_trips, "table": load_request_table,
                                                "fleetpy": _fleetpy}
_FLEETPY_OPTIONS = ("nodes_path", "crs", "columns", "start", "end", "passengers", "max_snap_m")


def load_demand(path: PathType, format: str, net: Network, **opts: Any) -> Requests:
    """Load requests with the loader for ``format``.

    Parameters
    ----------
    path : str or path
    format : {"tlc", "nodes", "table", "fleetpy"}
        :func:`load_tlc`, :func:`load_node_trips` (needs ``nodes_path=``), :func:`load_request_table`
        or :func:`starsplus.inputs.fleetpy.load_fleetpy_requests`.
    net : Network
    **opts
        Keyword options of that loader.

    Raises
    ------
    StarsError
        For an unknown format or an option the loader does not take.
    """
    fmt = str(format).strip().lower()
    if fmt not in _LOADERS:
        raise StarsError(f"unknown demand format {format!r}; expected one of {', '.join(_LOADERS)}", source=str(path))
    loader = _LOADERS[fmt]
    params = inspect.signature(loader).parameters
    allowed = ([k for k, v in params.items() if v.kind is inspect.Parameter.KEYWORD_ONLY] if fmt != "fleetpy"
               else list(_FLEETPY_OPTIONS))
    if fmt == "nodes":
        allowed.insert(0, "nodes_path")
    unknown = sorted(set(opts) - set(allowed))
    if unknown:
        raise StarsError(
            f"option(s) {', '.join(unknown)} do not apply to demand format {fmt!r}; allowed: {', '.join(allowed)}",
            source=str(path),
        )
    if fmt == "nodes":
        if opts.get("nodes_path") is None:
            raise StarsError("demand format 'nodes' needs nodes_path (the node coordinates file)", source=str(path))
        nodes_path = opts.pop("nodes_path")
        return loader(path, nodes_path, net, **opts)
    return loader(path, net, **opts)
