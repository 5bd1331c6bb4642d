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
    ``nodes.csv`` (``node_id,lat,lon``) and ``edges.csv`` (``source,target,length_m`` and an
    optional ``travel_time_s``), with header, plain or gzipped.

Every loader drops self-loops, keeps the fastest of parallel edges and keeps only the largest
strongly connected component (so every node can reach every other). Bad input raises
:class:`~starsplus.errors.StarsError` naming the file (and the line or edge at fault).
Keyword arguments ``**kw`` of the loaders go to :func:`build_network` (``speed_mph``,
``weights``, ``min_edge_time_s``).
"""

from __future__ import annotations

import gzip
import io
import os
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .errors import StarsError
from .geo import haversine_m, mph_to_mps
from .types import Network

PathLike = str | os.PathLike
FORMATS = ("auto", "graphml", "wallar", "dimacs", "csv")
WALLAR_DAYS = ("week", "sat", "sun")
_READ_ERRORS = (OSError, EOFError, zlib.error, UnicodeDecodeError, ValueError, pd.errors.ParserError,
                pd.errors.EmptyDataError, ET.ParseError)


def build_network(name: str, node_ids, lat, lon, src, dst, length_m, edge_time_s=None, *,
                  speed_mph: float = 17.5, weights: str = "speed", min_edge_time_s: float = 1.0,
                  source_files: Sequence[str] = ()) -> Network:
    """Clean an edge list and build the CSR :class:`Network`.

    Parameters
    ----------
    name : str
        Network name (names the input in errors when ``source_files`` is empty).
    node_ids, lat, lon : arrays (n,)
        Unique int node ids of the source; coordinates in WGS84 degrees.
    src, dst : int arrays (m,)
        Edge end points as positional indices 0..n-1 into the node arrays.
    length_m : float array (m,)
        Edge lengths in metres; NaN, infinite or negative values raise :class:`StarsError`.
    edge_time_s : float array (m,), optional
        Edge travel times in seconds; required when ``weights="network"``.
    speed_mph, weights : float, {"speed", "network"}
        Travel times are length / ``speed_mph`` (miles per hour) or ``edge_time_s``.
    min_edge_time_s : float
        Lower clamp in seconds on ``edge_time_s`` (real files contain zeros).
    source_files : sequence of str
        Files the network was read from.

    Returns
    -------
    Network
        Self-loops removed, the fastest of parallel edges kept, restricted to the largest
        strongly connected component (original node order kept), CSR sorted by (source, target).
    """
    where = source_files[0] if source_files else name
    if weights not in ("speed", "network"):
        raise StarsError(f"weights must be 'speed' or 'network', not {weights!r}", source="weights")
    if not speed_mph > 0:
        raise StarsError(f"speed_mph must be > 0, got {speed_mph!r}", source="speed_mph")
    node_ids = np.asarray(node_ids, dtype=np.int64)
    lat, lon = np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
    src, dst = np.asarray(src, dtype=np.int64), np.asarray(dst, dtype=np.int64)
    length = np.asarray(length_m, dtype=np.float64)
    n, m = node_ids.shape[0], src.shape[0]
    if n == 0 or lat.shape != (n,) or lon.shape != (n,) or dst.shape != (m,) or length.shape != (m,):
        raise StarsError(f"no nodes, or node/edge arrays of inconsistent lengths (n={n}, m={m})", source=where)
    if np.unique(node_ids).shape[0] != n:
        raise StarsError("node ids are not unique", source=where)

    def first_bad(bad: np.ndarray, what: str, show: Callable[[int], str]) -> None:
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise StarsError(f"{int(bad.sum())} {what} (first: {show(i)})", source=where)

    first_bad(~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180)),
              "nodes have invalid coordinates", lambda i: f"node {node_ids[i]}, lat={lat[i]}, lon={lon[i]}")
    if m and (min(src.min(), dst.min()) < 0 or max(src.max(), dst.max()) >= n):
        raise StarsError("edge end points are not valid node indices", source=where)
    edge = lambda i: f"edge {node_ids[src[i]]} -> {node_ids[dst[i]]}"
    first_bad(~np.isfinite(length) | (length < 0), "edges have a NaN, infinite or negative length",
              lambda i: f"{edge(i)}, {length[i]} m")
    clamped = 0
    if weights == "speed":
        time = length / mph_to_mps(speed_mph)
    else:
        if edge_time_s is None:
            raise StarsError("weights='network' needs edge travel times, but this network has none; "
                             "use weights='speed'", source=where)
        time = np.asarray(edge_time_s, dtype=np.float64)
        if time.shape != (m,):
            raise StarsError(f"edge_time_s has {time.shape[0]} values for {m} edges", source=where)
        first_bad(~np.isfinite(time) | (time < 0), "edges have a NaN or negative travel time",
                  lambda i: f"{edge(i)}, {time[i]} s")
        clamped = int((time < min_edge_time_s).sum())
        time = np.maximum(time, min_edge_time_s)

    keep = src != dst
    self_loops = int(m - keep.sum())
    order = np.flatnonzero(keep)[np.lexsort((length[keep], time[keep], dst[keep], src[keep]))]
    src, dst, length, time = src[order], dst[order], length[order], time[order]  # fastest first per pair
    first = np.ones(src.shape[0], dtype=bool)
    first[1:] = (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])
    src, dst, length, time = src[first], dst[first], length[first], time[first]
    if src.shape[0] == 0:
        raise StarsError("the network has no edges (after removing self-loops)", source=where)

    graph = csr_matrix((np.ones(src.shape[0], dtype=np.int8), (src, dst)), shape=(n, n))
    _, labels = connected_components(graph, directed=True, connection="strong")
    node_keep = labels == np.bincount(labels).argmax()
    new_index = np.cumsum(node_keep) - 1  # monotone, so the (source, target) order survives
    e_keep = node_keep[src] & node_keep[dst]
    src, dst = new_index[src[e_keep]], new_index[dst[e_keep]]
    n_new = int(node_keep.sum())
    indptr = np.zeros(n_new + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n_new), out=indptr[1:])
    info = {"self_loops_removed": self_loops, "duplicates_removed": int(first.shape[0] - first.sum()),
            "nodes_before_scc": n, "edges_before_scc": int(first.sum()), "nodes": n_new,
            "edges": int(e_keep.sum()), "weights": weights, "speed_mph": float(speed_mph),
            "min_edge_time_s": float(min_edge_time_s), "edge_times_clamped": clamped}
    return Network(name=name, node_ids=node_ids[node_keep], lat=lat[node_keep], lon=lon[node_keep],
                   indptr=indptr, indices=dst.astype(np.int32), length_m=np.ascontiguousarray(length[e_keep]),
                   travel_time_s=np.ascontiguousarray(time[e_keep]),
                   source_files=tuple(str(s) for s in source_files), dropped_nodes=n - n_new, info=info)


# ----------------------------------------------------------------------------- helpers

def _existing(path: PathLike, what: str = "file") -> Path:
    p = Path(path)
    if not p.exists():
        raise StarsError(f"{what} does not exist", source=str(p))
    return p


def _is_gz(path: Path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(2) == b"\x1f\x8b"


def _read_csv(path: Path, **kw) -> pd.DataFrame:
    try:
        return pd.read_csv(path, compression="gzip" if _is_gz(path) else None, **kw)
    except _READ_ERRORS as exc:
        raise StarsError(f"cannot read CSV: {exc}", source=str(path)) from None


def _positions(node_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Positional index of every id of ``ids`` in ``node_ids`` (-1 where unknown)."""
    order = np.argsort(node_ids, kind="stable")
    sorted_ids = node_ids[order]
    pos = np.minimum(np.searchsorted(sorted_ids, ids), sorted_ids.shape[0] - 1)
    return np.where(sorted_ids[pos] == ids, order[pos], -1)


def _map_edges(node_ids: np.ndarray, ids: np.ndarray, path: Path, line_of: Callable[[int], int],
               column: str) -> np.ndarray:
    pos = _positions(node_ids, ids)
    if (pos < 0).any():
        i = int(np.flatnonzero(pos < 0)[0])
        raise StarsError(f"line {line_of(i)}: {column} node id {int(ids[i])} is not a known node "
                         f"({int((pos < 0).sum())} unknown end points in all)", source=str(path))
    return pos


def _check_unique(node_ids: np.ndarray, path: Path, line_of: Callable[[int], int]) -> None:
    _, first, counts = np.unique(node_ids, return_index=True, return_counts=True)
    if (counts > 1).any():
        dup = np.flatnonzero(np.isin(node_ids, node_ids[first[counts > 1]]))[1]
        raise StarsError(f"line {line_of(int(dup))}: node id {int(node_ids[dup])} occurs more than once",
                         source=str(path))


def _column(df: pd.DataFrame, col, path: Path, header_lines: int, integer: bool = False) -> np.ndarray:
    """Column ``col`` as float64 (or int64 ids); names the first bad line of ``path``."""
    if integer and pd.api.types.is_integer_dtype(df[col]):
        return df[col].to_numpy(dtype=np.int64)
    vals = pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=np.float64)
    bad = np.isnan(vals) | ((vals % 1 != 0) if integer else False)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise StarsError(f"line {i + 1 + header_lines}: column {col!r} must hold "
                         f"{'integer ids' if integer else 'numbers'}, got {df[col].iloc[i]!r}", source=str(path))
    return vals.astype(np.int64) if integer else vals


def _need(df: pd.DataFrame, cols: Sequence, path: Path) -> None:
    """Check that ``df`` has ``cols`` (names, or for header-less files the count of columns)."""
    missing = [c for c in cols if c not in df.columns]
    if missing:
        what = f"column(s) {', '.join(map(str, missing))}" if isinstance(missing[0], str) else \
            f"{len(cols)} columns, found {df.shape[1]}"
        raise StarsError(f"missing {what}; columns found: {', '.join(map(str, df.columns))}", source=str(path))


def _find(directory: Path, stem: str) -> Path | None:
    return next((directory / f"{stem}{s}" for s in (".csv.gz", ".csv") if (directory / f"{stem}{s}").is_file()),
                None)


# ----------------------------------------------------------------------------- GraphML

def load_graphml(path: PathLike, *, name: str | None = None, **kw) -> Network:
    """Load an OSMnx GraphML file (plain or gzipped).

    Parameters
    ----------
    path : path-like
        The ``.graphml`` or ``.graphml.gz`` file.
    name : str, optional
        Network name; defaults to the file name without suffixes.

    Returns
    -------
    Network
        Lengths from the edge ``length`` attribute (m); network times from ``travel_time``
        or else ``time_mean`` (s).
    """
    p = _existing(path)
    where = str(p)
    keys: dict[str, str] = {}
    nodes: list[tuple[str, dict[str, str]]] = []
    edges: list[tuple[str, str, dict[str, str]]] = []
    undirected = False
    try:
        with (gzip.open(p, "rb") if _is_gz(p) else open(p, "rb")) as fh:
            for event, el in ET.iterparse(fh, events=("start", "end")):
                tag = el.tag.rsplit("}", 1)[-1]
                if event == "start":
                    undirected = undirected or (tag == "graph" and el.get("edgedefault") == "undirected")
                elif tag == "key":
                    keys[el.get("id", "")] = el.get("attr.name", el.get("id", ""))
                elif tag in ("node", "edge"):
                    data = {d.get("key", ""): (d.text or "") for d in el if d.tag.rsplit("}", 1)[-1] == "data"}
                    if tag == "node":
                        nodes.append((el.get("id", ""), data))
                    else:
                        s, t = el.get("source", ""), el.get("target", "")
                        edges.append((s, t, data))
                        if el.get("directed", "false" if undirected else "true") == "false":
                            edges.append((t, s, data))
                    el.clear()
    except _READ_ERRORS as exc:
        raise StarsError(f"cannot parse GraphML: {exc}", source=where) from None
    node_attrs = sorted({keys.get(k, k) for _, d in nodes for k in d})
    edge_attrs = sorted({keys.get(k, k) for _, _, d in edges for k in d})

    def values(items: list[dict[str, str]], attr: str, label: Callable[[int], str]) -> np.ndarray:
        ids = [k for k, v in keys.items() if v == attr] + [attr]
        texts = [next((d[k] for k in ids if k in d), None) for d in items]
        arr = pd.to_numeric(pd.Series(texts, dtype=object), errors="coerce").to_numpy(dtype=np.float64)
        if np.isnan(arr).any():
            raise StarsError(f"{label(int(np.flatnonzero(np.isnan(arr))[0]))} has no numeric {attr!r} attribute",
                             source=where)
        return arr

    node_data = [d for _, d in nodes]
    coords = None
    for la, lo in (("lat", "lon"), ("y", "x")):
        if la in node_attrs and lo in node_attrs:
            cand = [values(node_data, c, lambda i: f"node {nodes[i][0]}") for c in (la, lo)]
            if la == "lat" or (np.abs(cand[0]).max() <= 90 and np.abs(cand[1]).max() <= 180):
                coords = cand
                break
    if coords is None:
        raise StarsError(f"the graph has no node coordinates (x/y or lat/lon in degrees); node attributes "
                         f"found: {node_attrs or 'none'}; edge attributes found: {edge_attrs or 'none'}",
                         source=where)
    raw_ids = [i for i, _ in nodes]
    try:
        node_ids = np.array([int(i) for i in raw_ids], dtype=np.int64)
    except ValueError:
        raise StarsError(f"node ids must be integers (OSM ids), found e.g. {raw_ids[0]!r}", source=where) from None
    _check_unique(node_ids, p, lambda i: i + 1)
    index = {s: i for i, s in enumerate(raw_ids)}
    unknown = next(((k, s if s not in index else t) for k, (s, t, _) in enumerate(edges)
                    if s not in index or t not in index), None)
    if unknown is not None:
        k, bad = unknown
        raise StarsError(f"edge #{k + 1} ({edges[k][0]} -> {edges[k][1]}) refers to unknown node id {bad}",
                         source=where)
    src = np.array([index[s] for s, _, _ in edges], dtype=np.int64)
    dst = np.array([index[t] for _, t, _ in edges], dtype=np.int64)
    edge_data = [d for _, _, d in edges]
    edge_label = lambda k: f"edge #{k + 1} ({edges[k][0]} -> {edges[k][1]})"
    length = values(edge_data, "length", edge_label)
    times = None
    if kw.get("weights", "speed") == "network":
        attr = next((a for a in ("travel_time", "time_mean") if a in edge_attrs), None)
        times = values(edge_data, attr, edge_label) if attr else None
    return build_network(name or p.name.split(".")[0], node_ids, coords[0], coords[1], src, dst, length,
                         times, source_files=(where,), **kw)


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
    files = {}
    for stem in ("points", "edges") + ((day,) if kw.get("weights", "speed") == "network" else ()):
        files[stem] = _find(d, stem)
        if files[stem] is None:
            raise StarsError(f"missing {stem}.csv.gz (or {stem}.csv)", source=str(d))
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


# ----------------------------------------------------------------------------- DIMACS

def _dimacs_read(path: Path, tag: bytes) -> tuple[list[bytes], Callable[[int], int], np.ndarray]:
    """(tokens of the ``p`` line, row -> 1-based line number, int64 (k, 3) fields of the ``tag`` lines)."""
    try:
        with (gzip.open(path, "rb") if _is_gz(path) else open(path, "rb")) as fh:
            lines = fh.read().splitlines()
    except _READ_ERRORS as exc:
        raise StarsError(f"cannot read DIMACS file: {exc}", source=str(path)) from None
    header = next((ln.split() for ln in lines if ln[:2] == b"p "), [b"p"])
    body = [ln for ln in lines if ln[:2] == tag]

    def line_of(i: int) -> int:
        return [k for k, ln in enumerate(lines) if ln[:2] == tag][i] + 1

    if not body:
        return header, line_of, np.zeros((0, 3), dtype=np.int64)
    try:
        df = pd.read_csv(io.BytesIO(b"\n".join(body)), sep=r"\s+", header=None, usecols=[1, 2, 3], dtype=np.int64)
    except _READ_ERRORS as exc:
        raise StarsError(f"malformed {tag.decode().strip()!r} line: {exc}", source=str(path)) from None
    return header, line_of, df.to_numpy()


def load_dimacs(gr_path: PathLike, co_path: PathLike | None = None, *, name: str | None = None,
                **kw) -> Network:
    """Load a 9th DIMACS challenge graph (``.gr``) with its coordinates (``.co``).

    Parameters
    ----------
    gr_path : path-like
        ``USA-road-d.*.gr[.gz]`` (weights in 0.1 m) or ``USA-road-t.*.gr[.gz]`` (time weights).
    co_path : path-like, optional
        Coordinates; by default ``gr_path`` with ``-t.`` -> ``-d.`` and ``.gr`` -> ``.co``.
    name : str, optional
        Network name; defaults to the file name without ``.gr[.gz]``.

    Returns
    -------
    Network
        With a ``-d.`` file ``length_m = w / 10``. With a ``-t.`` file ``length_m`` is the
        haversine distance and, for ``weights="network"``, ``travel_time_s = w * scale`` where
        ``scale`` (s per unit, ``info["dimacs_time_scale"]``) makes total length / total time
        equal ``speed_mph``: the unit is not stated, so the weights only set relative speeds.
    """
    gr = _existing(gr_path)
    if co_path is None:
        stem = gr.name.replace("-t.", "-d.")
        co_path = gr.with_name(stem.replace(".gr.gz", ".co.gz") if stem.endswith(".gr.gz")
                               else stem.removesuffix(".gr") + ".co")
    co = _existing(co_path)
    header, line_of, arcs = _dimacs_read(gr, b"a ")
    if len(header) < 4 or header[1] != b"sp" or not (header[2].isdigit() and header[3].isdigit()):
        raise StarsError(f"expected a header line 'p sp N M', got {b' '.join(header).decode(errors='replace')!r}",
                         source=str(gr))
    n_hdr, m_hdr = int(header[2]), int(header[3])
    if arcs.shape[0] != m_hdr:
        raise StarsError(f"header says {m_hdr} arcs but the file has {arcs.shape[0]} 'a' lines", source=str(gr))
    co_header, co_line_of, verts = _dimacs_read(co, b"v ")
    if co_header[-1] != str(n_hdr).encode() or verts.shape[0] != n_hdr:
        raise StarsError(f"expected a header 'p aux sp co {n_hdr}' and {n_hdr} 'v' lines (as in {gr.name}), got "
                         f"{b' '.join(co_header).decode(errors='replace')!r} and {verts.shape[0]} 'v' lines",
                         source=str(co))
    node_ids, lon, lat = verts[:, 0], verts[:, 1] / 1e6, verts[:, 2] / 1e6
    _check_unique(node_ids, co, co_line_of)
    src = _map_edges(node_ids, arcs[:, 0], gr, line_of, "source")
    dst = _map_edges(node_ids, arcs[:, 1], gr, line_of, "target")
    w = arcs[:, 2].astype(np.float64)
    is_time = "-t." in gr.name
    times, scale = None, None
    if is_time:
        length = haversine_m(lat[src], lon[src], lat[dst], lon[dst])
        if kw.get("weights", "speed") == "network":
            scale = float(length.sum() / (mph_to_mps(kw.get("speed_mph", 17.5)) * max(w.sum(), 1.0)))
            times = w * scale
    else:
        length = w / 10.0
    net = build_network(name or gr.name.split(".gr")[0], node_ids, lat, lon, src, dst, length, times,
                        source_files=(str(gr), str(co)), **kw)
    net.info.update(dimacs_weight="time" if is_time else "distance_0.1m", dimacs_time_scale=scale)
    return net


# ----------------------------------------------------------------------------- plain CSV

def load_csv_network(path_or_dir: PathLike, *, nodes: PathLike | None = None, edges: PathLike | None = None,
                     name: str | None = None, **kw) -> Network:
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

    Returns
    -------
    Network
        Nodes from columns ``node_id, lat, lon`` (degrees); edges from ``source, target,
        length_m`` (m) and the optional ``travel_time_s`` (s, used for ``weights="network"``).
    """
    base = _existing(path_or_dir, "network path")
    d = base if base.is_dir() else base.parent
    nodes = base if nodes is None and not base.is_dir() else nodes
    nf, ef = (_existing(d / given if given is not None else (_find(d, stem) or d / f"{stem}.csv"))
              for given, stem in ((nodes, "nodes"), (edges, "edges")))
    nd, ed = _read_csv(nf), _read_csv(ef)
    _need(nd, ("node_id", "lat", "lon"), nf)
    _need(ed, ("source", "target", "length_m"), ef)
    node_ids = _column(nd, "node_id", nf, 1, integer=True)
    _check_unique(node_ids, nf, lambda i: i + 2)
    lat, lon = _column(nd, "lat", nf, 1), _column(nd, "lon", nf, 1)
    src = _map_edges(node_ids, _column(ed, "source", ef, 1, integer=True), ef, lambda i: i + 2, "source")
    dst = _map_edges(node_ids, _column(ed, "target", ef, 1, integer=True), ef, lambda i: i + 2, "target")
    times = None
    if kw.get("weights", "speed") == "network" and "travel_time_s" in ed.columns:
        times = _column(ed, "travel_time_s", ef, 1)
    return build_network(name or d.resolve().name, node_ids, lat, lon, src, dst, _column(ed, "length_m", ef, 1),
                         times, source_files=(str(nf), str(ef)), **kw)


# ----------------------------------------------------------------------------- dispatch and queries

def detect_format(path: PathLike) -> str:
    """Guess the format of ``path``: ``"graphml"``, ``"wallar"``, ``"dimacs"`` or ``"csv"``."""
    p = _existing(path, "network path")
    if p.is_dir():
        if _find(p, "edges") and (_find(p, "points") or _find(p, "nodes")):
            return "wallar" if _find(p, "points") else "csv"
        raise StarsError(f"cannot tell the network format of this directory: expected points.csv.gz + "
                         f"edges.csv.gz (wallar) or nodes.csv + edges.csv (csv); found "
                         f"{sorted(f.name for f in p.iterdir())[:10]}", source=str(p))
    low = p.name.lower()
    for suffixes, fmt in (((".graphml", ".graphml.gz"), "graphml"), ((".gr", ".gr.gz"), "dimacs"),
                          ((".csv", ".csv.gz"), "csv")):
        if low.endswith(suffixes):
            return fmt
    raise StarsError("cannot tell the network format from the file name (expected .graphml[.gz], "
                     ".gr[.gz], a nodes .csv or a directory)", source=str(p))


def load_network(path: PathLike, format: str = "auto", *, speed_mph: float = 17.5, weights: str = "speed",
                 day: str = "sun", hour: int = 8) -> Network:
    """Load a road network in any supported format.

    Parameters
    ----------
    path : path-like
        File or directory (see the module docstring).
    format : {"auto", "graphml", "wallar", "dimacs", "csv"}
        ``"auto"`` detects it from the path (:func:`detect_format`).
    speed_mph, weights, day, hour
        As for :func:`build_network` and :func:`load_wallar`.

    Returns
    -------
    Network
    """
    if format not in FORMATS:
        raise StarsError(f"network format must be one of {FORMATS}, not {format!r}", source="format")
    _existing(path, "network path")
    fmt = detect_format(path) if format == "auto" else format
    kw = {"speed_mph": speed_mph, "weights": weights}
    if fmt == "wallar":
        return load_wallar(path, day=day, hour=hour, **kw)
    return {"graphml": load_graphml, "dimacs": load_dimacs, "csv": load_csv_network}[fmt](path, **kw)


def max_speed_mps(net: Network) -> float:
    """Largest great-circle speed over the edges, haversine(u, v) / travel time, in m/s.

    No path covers straight-line distance faster, so ``distance / max_speed_mps(net)`` is a
    sound lower bound on travel time (for pruning). ``inf`` if an edge of non-zero extent
    has zero travel time; 0.0 for a network without edges.
    """
    u, v, t = net.edge_sources, net.indices, net.travel_time_s
    d = haversine_m(net.lat[u], net.lon[u], net.lat[v], net.lon[v])
    if ((t <= 0) & (d > 0)).any():
        return float("inf")
    return float((d[t > 0] / t[t > 0]).max()) if (t > 0).any() else 0.0


def edge_index(net: Network, u: int, v: int) -> int:
    """Index of edge ``u -> v`` (internal ids) in the CSR arrays, or -1 if there is none."""
    lo, hi = int(net.indptr[u]), int(net.indptr[u + 1])
    k = lo + int(np.searchsorted(net.indices[lo:hi], v))
    return k if k < hi and int(net.indices[k]) == v else -1
