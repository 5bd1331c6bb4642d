"""The cover cache as a distance oracle: queries by lookups, paths by distance-pruned search.

Layout (flat arrays, so the numba kernels take one tuple; ``k`` partitions, ``n`` nodes):

* ``part[v]``, ``col[v]``: the partition holding destination ``v`` and its column there;
* ``cov_row[p * n + u]``, ``cov_d[p * n + u]``: source ``u``'s cover node in partition ``p`` (its
  row in that partition's matrix) and the time to it; a negative row ``-1 - q`` points to the
  cover *set* ``ov_ptr[q]:ov_ptr[q + 1]`` of ``ov_row``/``ov_d`` (the forked sources, ``L >= 2``);
* ``matrix[m_off[p] + row * m_cols[p] + col]``: cover node to destination, seconds.

``dist(u, v) = min over the cover set w of u in part(v) of dist(u, w) + dist(w, v)``: one or a
few lookups, exact (up to float32 rounding). Path queries follow the paper's pruning: from ``s``,
the next node towards ``t`` is the neighbour ``w`` minimising ``time(s, w) + dist(w, t)``, which
lies on a shortest path, so a path costs its length times the degree in lookups.

:func:`starsplus.oracle.query.tt` and :func:`starsplus.oracle.query.next_hop` dispatch on the oracle's
type, so every kernel runs on either oracle without change.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import overload

from starsplus._compile.cache import njit


class CoverArrays(NamedTuple):
    """The cover cache as stored on disk (the layout of the module docstring; ``n`` nodes)."""

    part: np.ndarray  # int32 (n,)
    col: np.ndarray  # int32 (n,)
    cov_row: np.ndarray  # int32 (k * n,)
    cov_d: np.ndarray  # float32 (k * n,)
    m_off: np.ndarray  # int64 (k,)
    m_cols: np.ndarray  # int64 (k,)
    matrix: np.ndarray  # float32 (sum |C_p| |D_p|,)
    ov_ptr: np.ndarray  # int64 (n_sets + 1,)
    ov_row: np.ndarray  # int32
    ov_d: np.ndarray  # float32
    n: int


class CoverKernel(NamedTuple):
    """The layout the kernels read (derived from :class:`CoverArrays` on load): fewer arrays and
    fewer cache lines per lookup. ``tab[b] = (partition, m_off + col, m_cols)``; ``cov[e] = (row,
    bits of the float32 time)``, and ``cov_f`` is the same memory seen as float32."""

    tab: np.ndarray  # int64 (n, 3)
    cov: np.ndarray  # int32 (k * n, 2)
    cov_f: np.ndarray  # float32 (k * n, 2), a view of cov
    matrix: np.ndarray
    ov_ptr: np.ndarray
    ov_row: np.ndarray
    ov_d: np.ndarray
    n: int


def kernel_view(c: CoverArrays) -> CoverKernel:
    """The kernels' layout of a cache (about 8 bytes per source and partition, copied once)."""
    p = np.asarray(c.part, np.int64)
    tab = np.ascontiguousarray(np.column_stack([p, np.asarray(c.m_off)[p] + np.asarray(c.col),
                                                np.asarray(c.m_cols)[p]]).astype(np.int64))
    cov = np.empty((np.asarray(c.cov_row).size, 2), np.int32)
    cov[:, 0] = c.cov_row
    cov_f = cov.view(np.float32)
    cov_f[:, 1] = c.cov_d
    return CoverKernel(tab, cov, cov_f, c.matrix, c.ov_ptr, c.ov_row, c.ov_d, c.n)


class SourceCover(NamedTuple):
    """The symmetrical version (partitions of *sources*): a destination-partition cache of the
    reversed graph, queried with the ends swapped, ``dist(u, v) = dist_rev(v, u)``. Its partitions
    group the sources of a region, and each destination's cover lies on the common end of the
    paths reaching it from that region."""

    inner: CoverKernel
    n: int


class CoverHops(NamedTuple):
    """What path queries need: the cache and the graph (CSR with edge travel times)."""

    cache: CoverKernel | SourceCover
    indptr: np.ndarray
    indices: np.ndarray
    weight: np.ndarray


@njit(cache=True, inline="always")
def cover_tt(c, a, b):
    """Travel time (s) from ``a`` to ``b`` by cover lookups (on :class:`CoverArrays`, the storage layout)."""
    p = c.part[b]
    e = p * c.n + a
    r = c.cov_row[e]
    base = c.m_off[p]
    cols = c.m_cols[p]
    j = c.col[b]
    if r >= 0:
        return np.float64(c.cov_d[e]) + np.float64(c.matrix[base + r * cols + j])
    q = -1 - r
    best = np.inf
    for i in range(c.ov_ptr[q], c.ov_ptr[q + 1]):
        x = np.float64(c.ov_d[i]) + np.float64(c.matrix[base + c.ov_row[i] * cols + j])
        if x < best:  # noqa: PLR1730 - a branch: numba's min() here made every lookup 6x slower
            best = x
    return best


@njit(cache=True, inline="always")
def kernel_tt(c, a, b):
    """:func:`cover_tt` on the kernels' layout (:class:`CoverKernel`)."""
    tab = c.tab
    p = tab[b, 0]
    e = p * c.n + a
    r = c.cov[e, 0]
    if r >= 0:
        return np.float64(c.cov_f[e, 1]) + np.float64(c.matrix[tab[b, 1] + r * tab[b, 2]])
    q = -1 - r
    base = tab[b, 1]
    cols = tab[b, 2]
    best = np.inf
    for i in range(c.ov_ptr[q], c.ov_ptr[q + 1]):
        x = np.float64(c.ov_d[i]) + np.float64(c.matrix[base + c.ov_row[i] * cols])
        if x < best:  # noqa: PLR1730 - a branch: numba's min() here made every lookup 6x slower
            best = x
    return best


def cover_lookup(c, a, b) -> float:
    """Travel time from ``a`` to ``b`` on any layout of the cache (storage, kernels', source-partition)."""
    if isinstance(c, SourceCover):
        return float(kernel_tt(c.inner, b, a))
    return float(kernel_tt(c, a, b) if isinstance(c, CoverKernel) else cover_tt(c, a, b))


@overload(cover_lookup, inline="always")
def _cover_lookup(c, a, b):
    cls = getattr(c, "instance_class", None)
    if cls is SourceCover:
        return lambda c, a, b: kernel_tt(c.inner, b, a)
    if cls is CoverKernel:
        return lambda c, a, b: kernel_tt(c, a, b)
    return lambda c, a, b: cover_tt(c, a, b)


@njit(cache=True)
def cover_next_hop(h, t, s):
    """The node after ``s`` on a shortest path to ``t`` (``t`` itself at ``t``).

    The out-neighbour ``w`` minimising ``weight(s, w) + dist(w, t)``, ties to the lowest id: the
    rule of :func:`starsplus.oracle.matrix.canonical_next_hops`, so both oracles give the same paths.
    """
    if s == t:
        return t
    best = np.inf
    bw = -1
    for e in range(h.indptr[s], h.indptr[s + 1]):
        w = h.indices[e]
        x = h.weight[e] + cover_lookup(h.cache, w, t)
        if x < best or (x == best and w < bw):
            best = x
            bw = w
    return bw


def assemble(parts: list[dict], n: int) -> CoverArrays:
    """Flatten the partitions (:func:`starsplus.oracle.cover.build.build_partition`) into one cache."""
    k = len(parts)
    part = np.full(n, -1, np.int32)
    col = np.zeros(n, np.int32)
    cov_row = np.empty(k * n, np.int32)
    cov_d = np.empty(k * n, np.float32)
    m_off = np.zeros(k, np.int64)
    m_cols = np.zeros(k, np.int64)
    sizes = [p["matrix"].size for p in parts]
    matrix = np.empty(int(sum(sizes)), np.float32)
    ov_ptr, ov_row, ov_d = [np.zeros(1, np.int64)], [], []
    n_sets, n_items, off = 0, 0, 0
    for i, p in enumerate(parts):
        part[p["dest"]] = i
        col[p["dest"]] = np.arange(p["dest"].size)
        rows = p["cov_row"].astype(np.int64)
        forked = rows < 0
        rows[forked] -= n_sets  # the partition's own set numbers, shifted past the earlier ones
        cov_row[i * n:(i + 1) * n] = rows
        cov_d[i * n:(i + 1) * n] = p["cov_d"]
        m_off[i], m_cols[i] = off, p["dest"].size
        matrix[off:off + sizes[i]] = p["matrix"].reshape(-1)
        off += sizes[i]
        ov_ptr.append(p["ov_ptr"][1:] + n_items)
        ov_row.append(p["ov_row"])
        ov_d.append(p["ov_d"])
        n_sets += p["ov_ptr"].size - 1
        n_items += p["ov_row"].size
    if (part < 0).any():
        raise ValueError("the partitions do not cover every node")
    return CoverArrays(part, col, cov_row, cov_d, m_off, m_cols, matrix, np.concatenate(ov_ptr),
                       np.concatenate(ov_row).astype(np.int32) if ov_row else np.zeros(0, np.int32),
                       np.concatenate(ov_d).astype(np.float32) if ov_d else np.zeros(0, np.float32), n)


def nbytes(c: CoverArrays | CoverKernel | SourceCover) -> int:
    """Size of the cache in bytes (of its arrays, in any layout)."""
    if isinstance(c, SourceCover):
        return nbytes(c.inner)
    return int(sum(a.nbytes for a in c if isinstance(a, np.ndarray)))


def mean_cover_size(c: CoverArrays) -> float:
    """Lookups per distance query, averaged over all (source, partition) pairs."""
    forked = c.cov_row < 0
    q = -1 - c.cov_row[forked].astype(np.int64)
    extra = (c.ov_ptr[q + 1] - c.ov_ptr[q]).sum() if q.size else 0
    return float((c.cov_row.size - q.size + extra) / c.cov_row.size)
