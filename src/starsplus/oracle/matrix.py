"""Distance oracle: travel times and shortest paths between network nodes.

The interface is two arrays that the numba kernels take directly:

``time_to[t, s]``  float32, shortest travel time in seconds from ``s`` to ``t``;
``next_hop_to[t, s]``  int16/int32, the node after ``s`` on that shortest path (``t`` at ``t``).

Rows are indexed by *target*: a vehicle walking towards one stop reads a single row, and the
pruning bound for one request origin reads a single row, both cache-friendly. Use
:func:`travel_time` (``tt(a, b) = time_to[b, a]``) rather than indexing by hand.

This first implementation is the full all-pairs matrix (scipy.sparse.csgraph Dijkstra on the
reversed graph, so the predecessor tree of target ``t`` *is* the next-hop table towards ``t``).
It is cached on disk under a hash of the network and its weights, and refuses to start, before
allocating anything, when the matrices would not fit in memory. The paper's cover cache for city
scale will be a second implementation of the same interface.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import dijkstra

from starsplus.errors import StarsError
from starsplus.oracle.query import shortest_path
from starsplus.types import Network

CACHE_ENV = "STARSPLUS_CACHE"
_FORMAT_VERSION = "matrix-v1"


@dataclass
class MatrixOracle:
    """All-pairs travel times and next hops (see module docstring for the layout)."""

    time_to: np.ndarray
    next_hop_to: np.ndarray
    key: str = ""
    cache_hit: bool = False
    build_s: float = 0.0

    @property
    def n_nodes(self) -> int:
        return int(self.time_to.shape[0])

    @property
    def nbytes(self) -> int:
        return int(self.time_to.nbytes + self.next_hop_to.nbytes)

    def travel_time(self, s, t) -> np.ndarray:
        """Travel time in seconds from ``s`` to ``t`` (scalars or arrays), float64."""
        return self.time_to[np.asarray(t), np.asarray(s)].astype(np.float64)

    def path(self, s: int, t: int) -> np.ndarray:
        """Node sequence of the shortest path from ``s`` to ``t`` (both included)."""
        return shortest_path(self.next_hop_to, int(s), int(t))


def network_key(net: Network) -> str:
    """Hash of the network topology and travel times (the oracle's cache key)."""
    h = hashlib.sha256(_FORMAT_VERSION.encode())
    for a in (net.indptr, net.indices, net.travel_time_s):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:32]


def _available_bytes() -> int:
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
    avail = _available_bytes() if max_memory_gb is None else int(max_memory_gb * 1e9)
    budget = int(avail * 0.8) if max_memory_gb is None else avail
    if need > budget:
        raise StarsError(
            f"the full distance matrix for {n:,} nodes needs {need / 1e9:,.1f} GB "
            f"(float32 times + {hop_dtype(n).name} next hops) but only {budget / 1e9:,.1f} GB may be used; "
            "use a smaller network (e.g. clip it) or a memory-lean oracle",
            source="network.oracle",
        )


def cache_dir(explicit: str | os.PathLike | None = None) -> Path:
    """Directory for oracle caches: ``explicit``, ``$STARSPLUS_CACHE`` or ``~/.cache/starsplus``."""
    if explicit:
        return Path(explicit)
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "starsplus"


def compute_matrices(net: Network, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """All-pairs shortest travel times and next hops by Dijkstra on the reversed graph."""
    n = net.n_nodes
    from starsplus.oracle.cover.build import (
        reversed_graph,  # keeps the fastest of parallel edges (scipy would add them)
    )

    # Reversed graph: an edge u->v becomes v->u, so the tree rooted at t gives next hops to t.
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s, n)
    time_to = np.empty((n, n), dtype=np.float32)
    next_hop_to = np.empty((n, n), dtype=hop_dtype(n))
    for lo in range(0, n, chunk):
        idx = np.arange(lo, min(n, lo + chunk))
        dist, pred = dijkstra(rev, directed=True, indices=idx, return_predecessors=True)
        if not np.isfinite(dist).all():
            raise StarsError("network is not strongly connected; the oracle needs every pair reachable")
        pred[np.arange(idx.size), idx] = idx
        time_to[idx] = dist
        next_hop_to[idx] = pred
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
        Cache directory (default: ``$STARSPLUS_CACHE`` or ``~/.cache/starsplus``).
    use_cache : bool
        Read and write the cache (False: always compute, write nothing).
    max_memory_gb : float, optional
        Memory budget; by default 80% of the memory available now.
    """
    check_fits(net.n_nodes, max_memory_gb)
    key = network_key(net)
    folder = cache_dir(cache) / "oracle" / key
    t0 = time.perf_counter()
    if use_cache and (folder / "next_hop_to.npy").exists():
        try:
            time_to = np.load(folder / "time_to.npy")
            next_hop_to = np.load(folder / "next_hop_to.npy")
            if time_to.shape == (net.n_nodes, net.n_nodes):
                return MatrixOracle(time_to, next_hop_to, key, True, time.perf_counter() - t0)
        except (OSError, ValueError):
            pass  # a damaged cache entry is recomputed below
    time_to, next_hop_to = compute_matrices(net)
    if use_cache:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            for name, arr in (("time_to", time_to), ("next_hop_to", next_hop_to)):
                tmp = folder / f"{name}.{os.getpid()}.tmp.npy"
                np.save(tmp, arr)
                os.replace(tmp, folder / f"{name}.npy")  # atomic: readers never see half a file
        except OSError:
            pass  # a read-only cache only costs the recomputation next time
    return MatrixOracle(time_to, next_hop_to, key, False, time.perf_counter() - t0)


def fits(n: int, max_memory_gb: float | None = None) -> bool:
    """Whether the full matrix of ``n`` nodes fits the memory budget."""
    try:
        check_fits(n, max_memory_gb)
    except StarsError:
        return False
    return True
