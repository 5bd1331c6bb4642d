"""Distance oracle: travel times and shortest paths between network nodes.

The interface is two arrays that the numba kernels take directly:

``time_to[t, s]``  float32, shortest travel time in seconds from ``s`` to ``t``;
``next_hop_to[t, s]``  int16/int32, the node after ``s`` on that shortest path (``t`` at ``t``).

Rows are indexed by *target*: a vehicle walking towards one stop reads a single row, and the
pruning bound for one request origin reads a single row, both cache-friendly. Use
:func:`travel_time` (``tt(a, b) = time_to[b, a]``) rather than indexing by hand.

This implementation is the full all-pairs matrix: times by scipy.sparse.csgraph Dijkstra on the
reversed graph, next hops by one rule shared with the cover cache (:func:`canonical_next_hops`),
so that with exact path times (edge times in whole :data:`starsplus.types.TIME_QUANTUM_S`) a run
is the same on either oracle.
It is cached on disk (:mod:`starsplus.diskcache`) under a hash of the network and its weights,
and refuses to start, before allocating anything, when the matrices would not fit in memory. The
paper's cover cache for city scale will be a second implementation of the same interface.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from scipy.sparse.csgraph import dijkstra

from starsplus._compile.cache import njit
from starsplus.diskcache import entry, get_or_build, make_key
from starsplus.errors import StarsError
from starsplus.oracle.query import shortest_path
from starsplus.types import Network

_FORMAT_VERSION = "matrix-v2"  # the key's version (v2: canonical next hops); older entries are rebuilt once


@dataclass
class MatrixOracle:
    """All-pairs travel times and next hops (see module docstring for the layout); an
    :class:`~starsplus.oracle.protocol.Oracle`."""

    time_to: np.ndarray
    next_hop_to: np.ndarray
    key: str = ""
    cache_hit: bool = False
    build_s: float = 0.0

    @property
    def n_nodes(self) -> int:
        """Number of nodes (the side of the matrices)."""
        return int(self.time_to.shape[0])

    @property
    def nbytes(self) -> int:
        """Memory held by the two matrices, in bytes."""
        return int(self.time_to.nbytes + self.next_hop_to.nbytes)

    def travel_time(self, s: ArrayLike, t: ArrayLike) -> np.ndarray:
        """Travel time in seconds from ``s`` to ``t`` (scalars or arrays), float64."""
        return self.time_to[np.asarray(t), np.asarray(s)].astype(np.float64)

    def path(self, s: int, t: int) -> np.ndarray:
        """Node sequence of the shortest path from ``s`` to ``t`` (both included)."""
        return shortest_path(self.next_hop_to, int(s), int(t))


def network_key(net: Network) -> str:
    """Hash of the network topology and travel times: the oracle's cache key, ``network.oracle_key`` in ``run.json``."""
    return make_key(_FORMAT_VERSION, net.indptr, net.indices, net.travel_time_s)


def available_bytes() -> int:
    """Bytes of memory available now (``MemAvailable``; else the physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def hop_dtype(n: int) -> np.dtype:
    """Smallest signed integer type that holds node ids ``0..n-1``."""
    return np.dtype(np.int16) if n < 2**15 else np.dtype(np.int32)


def matrix_bytes(n: int) -> int:
    """Bytes the full matrix oracle needs for ``n`` nodes (times + next hops)."""
    return n * n * (4 + hop_dtype(n).itemsize)


def check_fits(n: int, max_memory_gb: float | None = None) -> None:
    """Raise :class:`StarsError` when the full matrices for ``n`` nodes would not fit."""
    need = matrix_bytes(n)
    avail = available_bytes() if max_memory_gb is None else int(max_memory_gb * 1e9)
    budget = int(avail * 0.8) if max_memory_gb is None else avail
    if need > budget:
        raise StarsError(
            f"the full distance matrix for {n:,} nodes needs {need / 1e9:,.1f} GB "
            f"(float32 times + {hop_dtype(n).name} next hops) but only {budget / 1e9:,.1f} GB may be used; "
            "use a smaller network (e.g. clip it) or a memory-lean oracle",
            source="network.oracle",
        )


@njit(cache=True)
def canonical_next_hops(indptr, indices, weight, time_to, out, t_lo, t_hi):
    """``out[t, s]`` for ``t_lo <= t < t_hi``: the out-neighbour ``w`` of ``s`` minimising
    ``weight(s, w) + time_to[t, w]``, ties to the lowest id.

    The rule both oracles follow (:func:`starsplus.oracle.cover.cache.cover_next_hop` is the same
    loop on the cache), so with exact path times (:data:`starsplus.types.TIME_QUANTUM_S`) they give
    the same paths, and a run is the same on either. ``out[t, t] = t``.

    Parameters
    ----------
    indptr : int64 array (n + 1,)
        The network's CSR index: the out-edges of ``s`` are
        ``indices[indptr[s]:indptr[s + 1]]``.
    indices : int32 array (m,)
        The edges' heads.
    weight : float64 array (m,)
        The edges' travel times (s, ``Network.travel_time_s``).
    time_to : float32 array (n, n)
        ``time_to[t, w]``, the shortest travel time (s) from ``w`` to ``t``.
    out : int16 or int32 array (n, n)
        Receives the next hops of the rows ``t_lo .. t_hi - 1`` (:func:`hop_dtype`).
    t_lo, t_hi : int
        The targets to do, ``t_lo <= t < t_hi``.
    """
    n = time_to.shape[0]
    for t in range(t_lo, t_hi):
        for s in range(n):
            if s == t:
                out[t, s] = t
                continue
            best = np.inf
            bw = -1
            for e in range(indptr[s], indptr[s + 1]):
                w = indices[e]
                x = weight[e] + np.float64(time_to[t, w])
                if x < best or (x == best and w < bw):
                    best = x
                    bw = w
            out[t, s] = bw


#: node pairs per call of scipy's Dijkstra or the next-hop kernel: calls of a fraction of a second,
#: so Ctrl-C (handled between calls) stops a large build at once
_PAIRS_PER_CALL = 2_000_000


def compute_matrices(net: Network, chunk: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """All-pairs shortest travel times (Dijkstra on the reversed graph) and canonical next hops.

    ``chunk`` destinations per call (default: about :data:`_PAIRS_PER_CALL` pairs); the result
    does not depend on it.
    """
    n = net.n_nodes
    from starsplus.oracle.cover.build import (
        reversed_graph,  # keeps the fastest of parallel edges (scipy would add them)
    )

    step = chunk or max(1, _PAIRS_PER_CALL // max(n, 1))
    # Reversed graph: an edge u->v becomes v->u, so the search rooted at t gives the times to t.
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s, n)
    time_to = np.empty((n, n), dtype=np.float32)
    for lo in range(0, n, step):
        idx = np.arange(lo, min(n, lo + step))
        dist = dijkstra(rev, directed=True, indices=idx)
        if not np.isfinite(dist).all():
            raise StarsError("network is not strongly connected; the oracle needs every pair reachable")
        time_to[idx] = dist
    next_hop_to = np.empty((n, n), dtype=hop_dtype(n))
    weight = np.asarray(net.travel_time_s, np.float64)
    for lo in range(0, n, step):
        canonical_next_hops(net.indptr, net.indices, weight, time_to, next_hop_to, lo, min(n, lo + step))
    return time_to, next_hop_to


def build_oracle(
    net: Network, *, cache: str | os.PathLike | None = None, use_cache: bool = True,
    max_memory_gb: float | None = None,
) -> MatrixOracle:
    """Load the matrix oracle for ``net`` from the disk cache, or compute and cache it.

    Parameters
    ----------
    net : Network
    cache : path, optional
        Cache root (default: ``$STARSPLUS_CACHE`` or ``~/.cache/starsplus``); the entry is
        ``<root>/oracle/<network_key>/``. A read-only root only costs the computation.
    use_cache : bool
        Read and write the cache (False: always compute, write nothing).
    max_memory_gb : float, optional
        Memory budget; by default 80% of the memory available now.
    """
    check_fits(net.n_nodes, max_memory_gb)
    key = network_key(net)
    n = net.n_nodes
    t0 = time.perf_counter()

    def save(value: tuple[np.ndarray, np.ndarray], folder: Path) -> None:
        np.save(folder / "time_to.npy", value[0])
        np.save(folder / "next_hop_to.npy", value[1])

    def load(folder: Path) -> tuple[np.ndarray, np.ndarray]:
        time_to, next_hop_to = np.load(folder / "time_to.npy"), np.load(folder / "next_hop_to.npy")
        if time_to.shape != (n, n) or next_hop_to.shape != (n, n):
            raise ValueError(f"{folder}: matrices of shape {time_to.shape}, expected {(n, n)}")
        return time_to, next_hop_to

    (time_to, next_hop_to), hit = get_or_build(entry("oracle", key, cache), lambda: compute_matrices(net), save, load,
                                               use_cache=use_cache, meta={"nodes": n})
    return MatrixOracle(time_to, next_hop_to, key, hit, time.perf_counter() - t0)


def fits(n: int, max_memory_gb: float | None = None) -> bool:
    """Whether the full matrix of ``n`` nodes fits the memory budget."""
    try:
        check_fits(n, max_memory_gb)
    except StarsError:
        return False
    return True
