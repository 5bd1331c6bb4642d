"""Cleaning an edge list into the CSR :class:`~starsplus.types.Network` every loader returns.

:func:`build_network` checks the node and edge arrays, sets travel times (length / speed, or
the file's own times, with missing ones replaced), drops self-loops, keeps the fastest of parallel edges and
keeps only the largest strongly connected component.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from starsplus.errors import StarsError
from starsplus.geo import mph_to_mps
from starsplus.inputs.columns import projected_hint
from starsplus.types import Network, quantize_times


def build_network(name: str, node_ids, lat, lon, src, dst, length_m, edge_time_s=None, *,
                  speed_mph: float = 17.5, weights: str = "auto", missing_times: str = "speed",
                  min_edge_time_s: float = 0.0, crs_key: str = "network.crs",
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
        Edge travel times in seconds (NaN where the file has none); required when ``weights="network"``.
    speed_mph : float
        Miles per hour: the speed of ``weights="speed"`` and of replaced times.
    weights : {"auto", "speed", "network"}
        Travel times are ``edge_time_s`` (``"network"``; ``"auto"`` when the file has any) or
        length / ``speed_mph`` (``"speed"``; ``"auto"`` when it has none).
    missing_times : {"speed", "error"}
        With the file's times: a missing (NaN), zero or negative time is replaced by length /
        ``speed_mph`` (``"speed"``) or is an error (``"error"``). Real sub-second times are kept.
    min_edge_time_s : float
        Seconds; the file's times below it are raised to it (0, the default: never).
    crs_key : str
        The config key named when coordinates look projected.
    source_files : sequence of str
        Files the network was read from.

    Returns
    -------
    Network
        Self-loops removed, the fastest of parallel edges kept, restricted to the largest
        strongly connected component (original node order kept), CSR sorted by (source, target).
    """
    where = source_files[0] if source_files else name
    if weights not in ("auto", "speed", "network"):
        raise StarsError(f"weights must be 'auto', 'speed' or 'network', not {weights!r}", source="weights")
    if missing_times not in ("speed", "error"):
        raise StarsError(f"missing_times must be 'speed' or 'error', not {missing_times!r}", source="missing_times")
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

    bad_xy = ~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180))
    hint = projected_hint(lat[bad_xy], lon[bad_xy], crs_key) if bad_xy.any() else ""
    first_bad(bad_xy, "nodes have invalid coordinates",
              lambda i: f"node {node_ids[i]}, lat={lat[i]}, lon={lon[i]}{hint}")
    if m and (min(src.min(), dst.min()) < 0 or max(src.max(), dst.max()) >= n):
        raise StarsError("edge end points are not valid node indices", source=where)
    edge = lambda i: f"edge {node_ids[src[i]]} -> {node_ids[dst[i]]}"
    first_bad(~np.isfinite(length) | (length < 0), "edges have a NaN, infinite or negative length",
              lambda i: f"{edge(i)}, {length[i]} m")
    file_time = None if edge_time_s is None else np.asarray(edge_time_s, dtype=np.float64)
    if file_time is not None and file_time.shape != (m,):
        raise StarsError(f"edge_time_s has {file_time.shape[0]} values for {m} edges", source=where)
    has_times = file_time is not None and bool(np.isfinite(file_time).any())
    if weights == "network" and not has_times:
        raise StarsError("weights='network' needs edge travel times, but this network has none; "
                         "use weights='speed'", source=where)
    used = "network" if weights == "network" or (weights == "auto" and has_times) else "speed"
    replaced = raised = 0
    speed_time = length / mph_to_mps(speed_mph)
    if used == "speed":
        time = speed_time
    else:
        assert file_time is not None
        missing = ~np.isfinite(file_time) | (file_time <= 0)
        if missing_times == "error":
            first_bad(missing, "edges have a missing, zero or negative travel time (network.missing_times = "
                      "'error')", lambda i: f"{edge(i)}, {file_time[i]} s")
        replaced = int(missing.sum())
        time = np.where(missing, speed_time, file_time)
        raised = int((time < min_edge_time_s).sum())
        time = np.maximum(time, min_edge_time_s)

    time = quantize_times(time)  # exact path sums: the same travel times on every oracle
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
            "edges": int(e_keep.sum()), "weights": used, "weights_asked": weights, "speed_mph": float(speed_mph),
            "edge_times_replaced": replaced, "missing_times": missing_times,
            "min_edge_time_s": float(min_edge_time_s), "edge_times_raised": raised}
    return Network(name=name, node_ids=node_ids[node_keep], lat=lat[node_keep], lon=lon[node_keep],
                   indptr=indptr, indices=dst.astype(np.int32), length_m=np.ascontiguousarray(length[e_keep]),
                   travel_time_s=np.ascontiguousarray(time[e_keep]),
                   source_files=tuple(str(s) for s in source_files), dropped_nodes=n - n_new, info=info)
