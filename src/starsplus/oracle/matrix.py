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
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit, types
from numba.core.errors import NumbaIRAssumptionWarning
from numba.extending import overload
from scipy.sparse.csgraph import dijkstra

from .cover.cache import cover_lookup, cover_next_hop
from .errors import StarsError
from .types import Network

# numba's pedantic IR check flags the loop variables of the cover lookup once it is inlined into
# a kernel's loops (a false alarm: the cover tests check the compiled results)
warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)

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


def tt(time_to, a, b) -> float:
    """Travel time (s) from node ``a`` to node ``b``, as float64, from either oracle.

    ``time_to`` is the full matrix (``time_to[b, a]``) or the cover cache
    (:class:`starsplus.cover.cache.CoverArrays`); in numba kernels the choice is made at compile
    time from the argument's type, so the same kernel serves both.
    """
    if isinstance(time_to, np.ndarray):
        return float(time_to[b, a])
    return cover_lookup(time_to, a, b)


@overload(tt, inline="always")
def _tt_kernel(time_to, a, b):
    if isinstance(time_to, types.Array):
        def matrix_tt(time_to, a, b):
            return np.float64(time_to[b, a])
        return matrix_tt

    def cache_tt(time_to, a, b):
        return cover_lookup(time_to, a, b)
    return cache_tt


def next_hop(next_hop_to, t, s) -> int:
    """The node after ``s`` on a shortest path to ``t``, from either oracle (see :func:`tt`)."""
    if isinstance(next_hop_to, np.ndarray):
        return int(next_hop_to[t, s])
    return int(cover_next_hop(next_hop_to, t, s))


@overload(next_hop, inline="always")
def _next_hop_kernel(next_hop_to, t, s):
    if isinstance(next_hop_to, types.Array):
        def matrix_hop(next_hop_to, t, s):
            return next_hop_to[t, s]
        return matrix_hop

    def cache_hop(next_hop_to, t, s):
        return cover_next_hop(next_hop_to, t, s)
    return cache_hop


@njit(cache=True)
def travel_times(time_to, a, b):
    """``tt(a[i], b[i])`` for arrays of nodes (s, float64)."""
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = tt(time_to, a[i], b[i])
    return out


@njit(cache=True)
def shortest_path(next_hop_to, s, t) -> np.ndarray:
    """Nodes of the shortest path ``s -> t`` by following next hops (linear in its length)."""
    k = 0
    u = s
    out = np.empty(64, dtype=np.int64)
    out[k] = u
    while u != t:
        u = next_hop(next_hop_to, t, u)
        if k + 1 >= out.shape[0]:
            bigger = np.empty(out.shape[0] * 2, dtype=np.int64)
            bigger[: k + 1] = out[: k + 1]
            out = bigger
        k += 1
        out[k] = u
    return out[: k + 1].copy()


@njit(cache=True)
def path_length(next_hop_to, indptr, indices, length_m, s, t) -> float:
    """Length in metres of the shortest-time path ``s -> t`` (sum of its edge lengths)."""
    total = 0.0
    u = s
    while u != t:
        v = next_hop(next_hop_to, t, u)
        best = np.inf
        for e in range(indptr[u], indptr[u + 1]):
            if indices[e] == v and length_m[e] < best:
                best = length_m[e]
        total += best
        u = v
    return total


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
    from .cover.build import reversed_graph  # keeps the fastest of parallel edges (scipy would add them)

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


def make_oracle(net: Network, kind: str = "matrix", *, cache: str | os.PathLike | None = None,
                max_memory_gb: float | None = None, partition_size: int = 500, min_len: int = 2, jobs: int = 2,
                progress=None, zones: str | os.PathLike | None = None, direction: str = "destination"):
    """The oracle ``kind`` (``matrix``, ``cache``, or ``auto``: the matrix when it fits).

    ``zones``: partition the cover cache by the taxi zones of this shapefile (zip) instead of
    k-means regions of ``partition_size`` nodes. ``direction``: partition the cache's
    destinations (the paper's scheme) or its sources (the symmetrical version).
    """
    if kind == "auto":
        kind = "matrix" if fits(net.n_nodes, max_memory_gb) else "cache"
    if kind == "matrix":
        return build_oracle(net, cache=cache, max_memory_gb=max_memory_gb)
    from .cover.oracle import build_cover_oracle

    labels, part = None, f"s{partition_size}"
    if zones is not None:
        from .cover.zones import read_taxi_zones, zone_partition

        x, y = net.projected()
        labels = zone_partition(net.lon, net.lat, read_taxi_zones(zones), x, y)
        part = "zones"
    name = f"{network_key(net)}-{part}-L{min_len}" + ("-src" if direction == "source" else "")
    return build_cover_oracle(net, cache_dir(cache) / "cover" / name, partition_size=partition_size,
                              min_len=min_len, jobs=jobs, progress=progress, key=name, labels=labels,
                              direction=direction)
