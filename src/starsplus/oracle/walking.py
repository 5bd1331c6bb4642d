"""The walking network and the meeting-point sets M_v (paper, 'ride-pooling model').

The walking network is the driving network made undirected, edge length in metres (a pedestrian
may walk a one-way street both ways), or the scenario's own (``[walk]``, :mod:`starsplus.oracle.walknet`). For every node ``v`` its meeting-point set ``M_v`` is every
node within ``D_w`` metres of walking, with that distance; ``v`` itself is always first (0 m),
so ``D_w = 0`` gives ``M_v = {v}`` and ride-pooling without meeting points (RP) is the same code
path as RPMP.

The sets are computed with one bounded Dijkstra per node in a compiled kernel (binary heap; a
search stops as soon as the next node is farther than ``D_w``), stored compactly as CSR
(``indptr``, ``nodes``, ``dist_m``; each row sorted by distance, then node id) and cached on disk
(:mod:`starsplus.diskcache`) under a hash of the network and ``D_w``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from starsplus._compile.cache import njit
from starsplus._sort import lex_order
from starsplus.diskcache import entry, get_or_build, make_key
from starsplus.oracle.walknet import WalkNetwork, combined_graph
from starsplus.types import Network

_FORMAT = "mp-v1"


@dataclass
class MeetingPoints:
    """Meeting-point sets in CSR form: ``M_v = nodes[indptr[v]:indptr[v+1]]`` (metres in ``dist_m``)."""

    indptr: np.ndarray  # int64 (n+1,)
    nodes: np.ndarray  # int32
    dist_m: np.ndarray  # float64, walking distance from v
    max_walk_m: float
    build_s: float = 0.0
    cache_hit: bool = False

    @property
    def mean_size(self) -> float:
        """Mean size of the meeting-point sets ``M_v`` (nodes per set)."""
        return float(np.diff(self.indptr).mean())

    def of(self, v: int) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, metres) of ``M_v``."""
        lo, hi = self.indptr[v], self.indptr[v + 1]
        return self.nodes[lo:hi], self.dist_m[lo:hi]


def walking_graph(net: Network) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undirected CSR (indptr, indices, length_m) of the driving network; parallel edges keep the shortest."""
    n = net.n_nodes
    src = np.concatenate([net.edge_sources, net.indices]).astype(np.int64)
    dst = np.concatenate([net.indices, net.edge_sources]).astype(np.int64)
    length = np.concatenate([net.length_m, net.length_m])
    order = np.lexsort((length, dst, src))
    src, dst, length = src[order], dst[order], length[order]
    keep = np.r_[True, (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])][: src.size]  # (empty when no edges)
    src, dst, length = src[keep], dst[keep], length[keep]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, src + 1, 1)
    return np.cumsum(indptr), dst.astype(np.int32), length.astype(np.float64)


@njit(cache=True)
def _heap_push(hk, hv, size, key, val):
    i = size
    hk[i] = key
    hv[i] = val
    while i > 0:
        parent = (i - 1) // 2
        if hk[parent] <= hk[i]:
            break
        hk[parent], hk[i] = hk[i], hk[parent]
        hv[parent], hv[i] = hv[i], hv[parent]
        i = parent
    return size + 1


@njit(cache=True)
def _heap_pop(hk, hv, size):
    key, val = hk[0], hv[0]
    size -= 1
    hk[0] = hk[size]
    hv[0] = hv[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        c = left
        if left + 1 < size and hk[left + 1] < hk[left]:
            c = left + 1
        if hk[i] <= hk[c]:
            break
        hk[c], hk[i] = hk[i], hk[c]
        hv[c], hv[i] = hv[i], hv[c]
        i = c
    return key, val, size


@njit(cache=True)
def bounded_dijkstra(indptr, indices, length, max_m, sources):
    """For each of ``sources``, the nodes within ``max_m`` (walking) and their distances, as CSR rows."""
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    touched = np.empty(n, dtype=np.int64)
    m = indices.shape[0]
    hk = np.empty(m + 1)
    hv = np.empty(m + 1, dtype=np.int64)
    out_ptr = np.zeros(sources.shape[0] + 1, dtype=np.int64)
    cap = 16 * sources.shape[0] + 16
    out_nodes = np.empty(cap, dtype=np.int32)
    out_dist = np.empty(cap)
    total = 0
    for k_src in range(sources.shape[0]):
        s = sources[k_src]
        nt = 0
        size = _heap_push(hk, hv, 0, 0.0, s)
        dist[s] = 0.0
        touched[nt] = s
        nt += 1
        start = total
        while size > 0:
            d, u, size = _heap_pop(hk, hv, size)
            if d > dist[u]:
                continue  # stale heap entry
            if total >= cap:
                cap *= 2
                grown_n = np.empty(cap, dtype=np.int32)
                grown_d = np.empty(cap)
                for q in range(total):  # loops, not slice assignments: less to compile (starsplus._sort)
                    grown_n[q] = out_nodes[q]
                    grown_d[q] = out_dist[q]
                out_nodes, out_dist = grown_n, grown_d
            out_nodes[total] = u
            out_dist[total] = d
            total += 1
            for e in range(indptr[u], indptr[u + 1]):
                w = indices[e]
                nd = d + length[e]
                if nd <= max_m and nd < dist[w]:
                    if dist[w] == np.inf:
                        touched[nt] = w
                        nt += 1
                    dist[w] = nd
                    size = _heap_push(hk, hv, size, nd, w)
        # the source first (popped first at 0 m), then by (distance, node id): a deterministic order
        seg_d = out_dist[start + 1:total].copy()
        seg_n = out_nodes[start + 1:total].copy()
        order = lex_order(seg_d, seg_n)
        for q in range(order.shape[0]):
            out_dist[start + 1 + q] = seg_d[order[q]]
            out_nodes[start + 1 + q] = seg_n[order[q]]
        out_ptr[k_src + 1] = total
        for k in range(nt):
            dist[touched[k]] = np.inf
    return out_ptr, out_nodes[:total].copy(), out_dist[:total].copy()


#: sources per call of the compiled kernel: short calls, so Ctrl-C is answered within a fraction of a second
_BLOCK = 4096


def bounded_dijkstra_all(indptr: np.ndarray, indices: np.ndarray, length: np.ndarray,
                         max_m: float, n_sources: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every node (the first ``n_sources`` ones, default all), the nodes within ``max_m`` metres
    (walking) and their distances, as CSR."""
    n = indptr.shape[0] - 1 if n_sources is None else n_sources
    ptrs, nodes, dists = [np.zeros(1, np.int64)], [], []
    offset = 0
    for lo in range(0, n, _BLOCK):
        ptr, nd, dd = bounded_dijkstra(indptr, indices, length, max_m, np.arange(lo, min(n, lo + _BLOCK)))
        ptrs.append(ptr[1:] + offset)
        offset += int(ptr[-1])
        nodes.append(nd)
        dists.append(dd)
    return (np.concatenate(ptrs), np.concatenate(nodes) if nodes else np.zeros(0, np.int32),
            np.concatenate(dists) if dists else np.zeros(0))


#: sources sampled by :func:`estimate_entries`
_SAMPLE = 256


def _graph(net: Network, walk: WalkNetwork | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return walking_graph(net) if walk is None else combined_graph(net.n_nodes, walk)


def estimate_entries(net: Network, max_walk_m: float, walk: WalkNetwork | None = None) -> int:
    """About how many (node, distance) entries the meeting-point sets of ``net`` hold at ``max_walk_m``.

    The mean set size of :data:`_SAMPLE` evenly spaced sources times the number of nodes: a few
    milliseconds, so a run can be refused before the sets are computed (:mod:`starsplus.sim.limits`).
    """
    n = net.n_nodes
    if max_walk_m <= 0 or n == 0:
        return n
    indptr, indices, length = _graph(net, walk)
    sample = np.unique(np.linspace(0, n - 1, min(n, _SAMPLE)).astype(np.int64))
    ptr, nodes, _ = bounded_dijkstra(indptr, indices, length, float(max_walk_m), sample)
    found = int((nodes < n).sum())  # driving nodes only: a walking network's own nodes are not meeting points
    return int(np.ceil(found / sample.size * n))


def _key(net: Network, max_walk_m: float, walk: WalkNetwork | None = None) -> str:
    if walk is None:
        return make_key(_FORMAT, net.indptr, net.indices, net.length_m, float(max_walk_m))
    return make_key(_FORMAT + "-walk", net.indptr, net.indices, net.length_m, float(max_walk_m), walk.net.indptr,
                    walk.net.indices, walk.net.length_m, walk.link, walk.link_m)


def _only_driving(ptr: np.ndarray, nodes: np.ndarray, dist: np.ndarray,
                  n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows' entries that are driving nodes (``< n``): walking nodes are not meeting points."""
    keep = nodes < n
    counts = np.add.reduceat(keep.astype(np.int64), ptr[:-1]) if nodes.size else np.zeros(n, np.int64)
    counts = np.where(np.diff(ptr) > 0, counts, 0)  # reduceat repeats the next value for empty rows
    out = np.zeros(ptr.shape[0], dtype=np.int64)
    np.cumsum(counts, out=out[1:])
    return out, nodes[keep], dist[keep]


def meeting_points(net: Network, max_walk_m: float, *, cache: str | os.PathLike | None = None,
                   use_cache: bool = True, walk: WalkNetwork | None = None) -> MeetingPoints:
    """The meeting-point sets of ``net`` for walks up to ``max_walk_m`` metres (cached on disk).

    ``walk``: walk on this walking network (:mod:`starsplus.oracle.walknet`) instead of the
    driving network made undirected; the sets still hold driving nodes only.
    """
    t0 = time.perf_counter()
    n = net.n_nodes
    if max_walk_m <= 0:
        return MeetingPoints(np.arange(n + 1, dtype=np.int64), np.arange(n, dtype=np.int32), np.zeros(n),
                             0.0, time.perf_counter() - t0, False)
    names = ("indptr", "nodes", "dist_m")

    def build() -> tuple[np.ndarray, ...]:
        indptr, indices, length = _graph(net, walk)
        found = bounded_dijkstra_all(indptr, indices, length, float(max_walk_m), n)
        return found if walk is None else _only_driving(*found, n)

    def save(value: tuple[np.ndarray, ...], folder: Path) -> None:
        for name, arr in zip(names, value):
            np.save(folder / f"{name}.npy", arr)

    def load(folder: Path) -> tuple[np.ndarray, ...]:
        value = tuple(np.load(folder / f"{name}.npy") for name in names)
        if value[0].shape != (n + 1,):
            raise ValueError(f"{folder}: indptr of shape {value[0].shape}, expected {(n + 1,)}")
        return value

    (ptr, nodes, dist), hit = get_or_build(entry("meeting_points", _key(net, max_walk_m, walk), cache), build, save, load,
                                           use_cache=use_cache, meta={"nodes": n, "max_walk_m": float(max_walk_m)})
    return MeetingPoints(ptr, nodes, dist, max_walk_m, time.perf_counter() - t0, hit)
