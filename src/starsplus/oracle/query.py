"""Queries on either oracle: travel times, next hops and paths.

:func:`tt` and :func:`next_hop` take the oracle's arrays (the full matrix, ``time_to[b, a]`` /
``next_hop_to[t, s]``, or the cover cache's kernel view); in numba kernels the choice is made at
compile time from the argument's type (``numba.extending.overload``), so every kernel of the
simulator runs unchanged on either oracle.
"""

from __future__ import annotations

import warnings

import numpy as np
from numba import types
from numba.core.errors import NumbaIRAssumptionWarning
from numba.extending import overload

from starsplus._compile.cache import njit
from starsplus.oracle.cover.cache import cover_lookup, cover_next_hop

# numba's pedantic IR check flags the loop variables of the cover lookup once it is inlined into
# a kernel's loops (a false alarm: the cover tests check the compiled results)
warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)

def tt(time_to, a, b) -> float:
    """Travel time (s) from node ``a`` to node ``b``, as float64, from either oracle.

    ``time_to`` is the full matrix (``time_to[b, a]``) or the cover cache
    (:class:`starsplus.oracle.cover.cache.CoverArrays`); in numba kernels the choice is made at compile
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
    """Length in metres of the shortest-time path ``s -> t`` (sum of its edge lengths).

    Parameters
    ----------
    next_hop_to : oracle
        The next hops: the matrix (``next_hop_to[t, s]``) or the cover cache's arrays
        (:func:`next_hop`).
    indptr : int64 array (n + 1,)
        The network's CSR index: the out-edges of ``u`` are
        ``indices[indptr[u]:indptr[u + 1]]``.
    indices : int32 array (m,)
        The edges' heads.
    length_m : float64 array (m,)
        The edges' lengths (m); of parallel edges the shortest counts.
    s, t : int
        The source and target nodes.

    Returns
    -------
    float
        The path's length (m), 0 when ``s == t``.
    """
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
