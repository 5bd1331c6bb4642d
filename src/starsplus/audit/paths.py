"""The audit's own shortest paths: ``scipy.sparse.csgraph.dijkstra`` on ``edges.parquet``.

:func:`_build_graph` turns ``nodes.parquet`` / ``edges.parquet`` into CSR matrices (fastest of
parallel edges for driving, shortest for walking); :func:`_pair_query` answers many
independent source -> target queries at once, in memory-bounded chunks of sources, and can
sum edge lengths along the paths it found (:func:`_path_lengths`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from starsplus.audit.read import _floats, _ints
from starsplus.errors import StarsError

_BUDGET = 2_000_000  #: Dijkstra rows x nodes per call (~25 MB with predecessors; calls short enough for Ctrl-C)


@dataclass
class _Graph:
    n: int
    csr: csr_matrix  # travel times, fastest of parallel edges
    keys: np.ndarray  # sorted u * n + v of csr's edges
    length: np.ndarray  # length_m of those edges
    walk: csr_matrix  # length_m, shortest of parallel edges (used undirected)
    walk_n: int = 0  # nodes of ``walk`` when the run has its own walking network (driving nodes first), else 0


def _great_circle_m(lat1: np.ndarray, lon1: np.ndarray, lat2: np.ndarray, lon2: np.ndarray) -> np.ndarray:
    """Metres along the sphere of radius 6,371,008.8 m (the audit's own: it imports no simulator code)."""
    p1, p2, dl = np.radians(lat1), np.radians(lat2), np.radians(lon2 - lon1)
    h = np.sin((p2 - p1) / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * 6_371_008.8 * np.arcsin(np.sqrt(np.minimum(h, 1.0)))


def _walk_graph(run_dir: Path, index: pd.Index, nodes: pd.DataFrame) -> tuple[csr_matrix, int, list[str]] | None:
    """The run's own walking network (``walk_nodes``, ``walk_edges``, ``walk_links`` .parquet), as
    one undirected graph: the driving nodes first (rows of ``index``), then the walking nodes; the
    links checked against the straight line between their ends. None when the run has none."""
    files = [run_dir / f"{t}.parquet" for t in ("walk_nodes", "walk_edges", "walk_links")]
    if not any(f.is_file() for f in files):
        return None
    wn, we, wl = (pd.read_parquet(f) if f.is_file() else None for f in files)
    if wn is None or we is None or wl is None:
        raise StarsError("a walking network needs walk_nodes, walk_edges and walk_links .parquet",
                         source=str(run_dir))
    n = len(index)
    w_index = pd.Index(_ints(wn["node_id"])[0])
    u, v = w_index.get_indexer(_ints(we["source"])[0]), w_index.get_indexer(_ints(we["target"])[0])
    d, w = index.get_indexer(_ints(wl["node_id"])[0]), w_index.get_indexer(_ints(wl["walk_node_id"])[0])
    if (u < 0).any() or (v < 0).any() or (d < 0).any() or (w < 0).any():
        raise StarsError("walk_edges / walk_links name a node that walk_nodes / nodes.parquet do not have",
                         source=str(run_dir))
    ln, lk = _floats(we["length_m"]), _floats(wl["length_m"])
    straight = _great_circle_m(_floats(nodes["lat"])[d], _floats(nodes["lon"])[d], _floats(wn["lat"])[w],
                               _floats(wn["lon"])[w])
    problems = [f"walk_links row {int(i)}: driving node {int(wl['node_id'].iloc[i])} linked to walking node "
                f"{int(wl['walk_node_id'].iloc[i])} with {lk[i]:.2f} m, but they are {straight[i]:.2f} m apart"
                for i in np.flatnonzero(~(np.abs(lk - straight) <= 0.5 + 0.005 * straight))[:20]]
    src = np.concatenate([u + n, d]).astype(np.int64)
    dst = np.concatenate([v + n, w + n]).astype(np.int64)
    length = np.concatenate([ln, lk])
    total = n + len(w_index)
    shortest = pd.DataFrame({"k": np.minimum(src, dst) * total + np.maximum(src, dst), "l": length})
    shortest = shortest.groupby("k", sort=True)["l"].min()
    a, b = shortest.index.to_numpy() // total, shortest.index.to_numpy() % total
    return csr_matrix((shortest.to_numpy(), (a, b)), shape=(total, total)), total, problems


def _build_graph(nodes: pd.DataFrame, edges: pd.DataFrame, run_dir: Path) -> tuple[pd.Index, _Graph]:
    node_ids, valid = _ints(nodes["node_id"])
    where = str(run_dir / "nodes.parquet")
    if not valid.all():
        raise StarsError("node_id must be integers", source=where)
    index = pd.Index(node_ids)
    if not index.is_unique:
        raise StarsError(f"duplicate node_id {int(index[index.duplicated()][0])}", source=where)
    n = len(index)
    where = str(run_dir / "edges.parquet")
    src_ids, ok_s = _ints(edges["source"])
    dst_ids, ok_t = _ints(edges["target"])
    u = index.get_indexer(src_ids)
    v = index.get_indexer(dst_ids)
    bad = ~ok_s | ~ok_t | (u < 0) | (v < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise StarsError(f"{int(bad.sum()):,} edge(s) with an endpoint not in nodes.parquet "
                         f"(first: row {i}, {edges['source'].iloc[i]} -> {edges['target'].iloc[i]})", source=where)
    tt = _floats(edges["travel_time_s"])
    ln = _floats(edges["length_m"])
    bad = ~(np.isfinite(tt) & (tt >= 0) & np.isfinite(ln) & (ln >= 0))
    if bad.any():
        raise StarsError(f"{int(bad.sum()):,} edge(s) with a negative or missing travel_time_s/length_m "
                         f"(first: row {int(np.flatnonzero(bad)[0])})", source=where)
    keep = u != v
    u, v, tt, ln = u[keep].astype(np.int64), v[keep].astype(np.int64), tt[keep], ln[keep]
    order = np.lexsort((ln, tt, v, u))  # per (u, v): fastest first, then shortest
    u, v, tt, ln = u[order], v[order], tt[order], ln[order]
    key = u * n + v
    first = np.r_[True, key[1:] != key[:-1]] if key.size else np.zeros(0, bool)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, u[first] + 1, 1)
    indptr = np.cumsum(indptr)
    csr = csr_matrix((tt[first], v[first].astype(np.int32), indptr), shape=(n, n))
    # walking: the shortest of parallel edges (either direction; dijkstra is run undirected)
    wk = pd.DataFrame({"k": key, "l": ln}).groupby("k", sort=True)["l"].min()
    wk_u, wk_v = wk.index.to_numpy() // max(n, 1), wk.index.to_numpy() % max(n, 1)
    walk = csr_matrix((wk.to_numpy(), (wk_u, wk_v)), shape=(n, n))
    return index, _Graph(n, csr, key[first], ln[first], walk)


def _pair_query(graph: csr_matrix, n: int, src: np.ndarray, dst: np.ndarray, limit: np.ndarray, *,
                directed: bool = True, need_len: np.ndarray | None = None,
                keys: np.ndarray | None = None, length: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Shortest distances ``src[i] -> dst[i]`` (inf when beyond ``limit[i]``), and optionally lengths.

    Dijkstra runs once per distinct source, in chunks of sources with similar limits so that at
    most ``_BUDGET`` distances are held at once (never an n x n matrix for a large network).
    ``need_len[i]``: also follow the predecessor tree back and sum ``length`` (aligned with
    ``keys = u * n + v``) along the path found; NaN where not asked or not reached.
    """
    m = src.shape[0]
    dist = np.full(m, np.inf)
    plen = np.full(m, np.nan)
    if m == 0:
        return dist, plen
    limit = np.where(np.isnan(limit), np.inf, np.maximum(limit, 0.0))
    sources, inv = np.unique(src, return_inverse=True)
    src_limit = np.full(sources.shape[0], -np.inf)
    np.maximum.at(src_limit, inv, limit)
    by_limit = np.argsort(src_limit, kind="stable")  # chunk sources of similar reach together
    rank = np.empty_like(by_limit)
    rank[by_limit] = np.arange(by_limit.size)
    pair_rank = rank[inv]
    pair_order = np.argsort(pair_rank, kind="stable")
    sorted_rank = pair_rank[pair_order]
    want_len = need_len is not None and bool(np.any(need_len))
    chunk = max(1, _BUDGET // max(n, 1))
    for lo in range(0, sources.shape[0], chunk):
        hi = min(lo + chunk, sources.shape[0])
        chunk_src = sources[by_limit[lo:hi]]
        lim = float(src_limit[by_limit[hi - 1]])
        kw = {"limit": lim} if np.isfinite(lim) else {}
        res = dijkstra(graph, directed=directed, indices=chunk_src, return_predecessors=want_len, **kw)
        d, pred = res if want_len else (res, None)
        a, b = np.searchsorted(sorted_rank, [lo, hi])
        pairs = pair_order[a:b]
        rows = pair_rank[pairs] - lo
        dist[pairs] = d[rows, dst[pairs]]
        if want_len:
            # want_len: need_len was given, and lengths need the keys, the lengths and the tree
            assert need_len is not None and keys is not None and length is not None and pred is not None
            sel = pairs[need_len[pairs] & np.isfinite(dist[pairs])]
            plen[sel] = _path_lengths(pred, pair_rank[sel] - lo, src[sel], dst[sel], n, keys, length)
        del d, pred, res
    return dist, plen


def _path_lengths(pred: np.ndarray, rows: np.ndarray, src: np.ndarray, dst: np.ndarray, n: int,
                  keys: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Sum of edge lengths along the predecessor trees from ``dst`` back to ``src`` (all walkers at once)."""
    total = np.zeros(rows.shape[0])
    cur = dst.astype(np.int64).copy()
    active = np.flatnonzero(cur != src)
    for _ in range(n + 1):
        if active.size == 0:
            break
        p = pred[rows[active], cur[active]].astype(np.int64)
        lost = p < 0
        if lost.any():  # cannot happen for a reached node; guard against an endless walk
            total[active[lost]] = np.nan
            active = active[~lost]
            p = p[~lost]
        e = np.searchsorted(keys, p * n + cur[active])
        total[active] += length[np.minimum(e, keys.size - 1)]
        cur[active] = p
        active = active[p != src[active]]
    return total
