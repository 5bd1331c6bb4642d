"""Building the cover cache, one partition at a time (paper, 'Shortest Paths Caching').

For a partition with destination set ``D`` (nodes of one region), every source ``u`` has its
shortest paths to ``D``; their common sub-path ``p_u`` starts at ``u`` and goes on while every
path takes the same next node. With the next-hop trees of the destinations (shortest paths from
each ``v in D`` on the reversed graph, :mod:`starsplus.oracle.cover.sssp`), ``p_u = [u] + p_w``
when all of ``u``'s next hops towards ``D`` are the same ``w`` (and ``u`` is not in ``D``), else
``p_u = [u]``: the sub-paths are the paths to the roots of a forest, which is how they are
computed here, in ``O(|D| n)``.

A node ``w`` on ``p_u`` *covers* ``u``: ``dist(u, v) = dist(u, w) + dist(w, v)`` for every
``v`` in ``D``. The cover set ``C`` must hit every ``p_u`` (a hitting set). With the
sub-paths of one forest the roots form the smallest hitting set (each root's own sub-path is
itself), so ``L = 1`` takes them. With the paper's extension (``L >= 2``), a sub-path
shorter than ``L`` nodes forks where it ends: each group of destinations reached through the same
next node continues on its own common sub-path, recursively until every branch has ``L`` nodes or
ends at a destination. ``u`` is then covered by a *set* of nodes, one per branch. The sets are
no longer a forest's, and the paper's greedy hitting set (a bucket queue, ``O(sum |sets|)``)
chooses ``C``.

The tables of the trees are ``(n, |D|)``, a node's row holding its times to (next hops towards)
every destination: the forest and the forking read a node's next hops towards the whole of ``D``
at a time, which in the ``(|D|, n)`` layout were ``|D|`` cache and TLB misses (the forking spent
7.6 s of a 723-destination partition on them).

Per partition the cache keeps, for every source, its cover node(s) and the distance to each, and
the ``|C| x |D|`` matrix of distances from the cover nodes to the destinations.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

from starsplus._compile.cache import njit
from starsplus.oracle.cover.sssp import (
    SOURCES_PER_SEARCH,
    scratch,
    shortest_trees,
    store_columns,
)


def reversed_graph(indptr: np.ndarray, indices: np.ndarray, weight: np.ndarray, n: int) -> csr_matrix:
    """The reversed graph (edge u->v becomes v->u), so Dijkstra from ``v`` gives next hops *to* ``v``."""
    src = np.repeat(np.arange(n, dtype=np.int32), np.diff(indptr))
    # parallel edges: keep the fastest (a sparse matrix built from duplicates would sum them)
    order = np.lexsort((weight, src, indices))
    row, col, w = indices[order], src[order], weight[order]
    first = np.ones(row.size, dtype=bool)
    first[1:] = (row[1:] != row[:-1]) | (col[1:] != col[:-1])
    return csr_matrix((w[first], (row[first], col[first])), shape=(n, n))


def search_graph(indptr: np.ndarray, indices: np.ndarray, weight: np.ndarray, n: int,
                 direction: str = "destination") -> csr_matrix:
    """The graph the partitions' shortest-path trees run on: the reversed graph for destination
    partitions, the graph itself (reversed twice, so parallel edges are merged the same way) for
    source partitions (the symmetrical version)."""
    rev = reversed_graph(indptr, indices, weight, n)
    if direction == "source":
        rev = reversed_graph(rev.indptr, rev.indices, rev.data, n)
    return rev


_BUFFERS: dict[str, np.ndarray] = {}  # per process: the (n, |D|) tables, reused between partitions


def _rows(name: str, shape: tuple[int, int], dtype) -> np.ndarray:
    """A ``shape`` table from a buffer kept between calls: a fresh 1-2 GB array per partition spent
    about as long in page faults (the kernel zeroing new pages) as in the shortest paths."""
    size = shape[0] * shape[1]
    buf = _BUFFERS.get(name)
    if buf is None or buf.size < size:
        buf = _BUFFERS[name] = np.empty(size, dtype)
    return buf[:size].reshape(shape)


def destination_trees(rev: csr_matrix, dest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Travel times to (float32) and next hops towards (int32) each destination, ``(n, |D|)``.

    Shortest-path trees on the reversed graph, :data:`~starsplus.oracle.cover.sssp.SOURCES_PER_SEARCH`
    destinations per search (:func:`starsplus.oracle.cover.sssp.bucket_trees`, about eight times
    as fast as one tree at a time). The tables are views of per-process buffers, valid until the next call.
    """
    n = rev.shape[0]
    indptr, indices = rev.indptr.astype(np.int64), rev.indices.astype(np.int32)
    weight = rev.data.astype(np.float64)
    delta, work = scratch(indptr, weight)
    dist = _rows("dist", (n, dest.size), np.float32)
    hop = _rows("hop", (n, dest.size), np.int32)
    for j0 in range(0, dest.size, SOURCES_PER_SEARCH):
        src = dest[j0:j0 + SOURCES_PER_SEARCH].astype(np.int64)
        la, pr = _rows("lab", (n, src.size), np.float64), _rows("prev", (n, src.size), np.int32)
        shortest_trees(indptr, indices, weight, src, delta, la, pr, work)
        if pr.min() < 0:
            raise ValueError("the network is not strongly connected")
        store_columns(la, pr, dist, hop, j0)
    return dist, hop


@njit(cache=True)
def forest(hop, is_dest):
    """``parent[u]`` (the common next hop, or -1 at a root), ``root[u]`` and ``depth[u]`` (hops to it);
    ``hop`` is ``(n, |D|)``."""
    n, d = hop.shape
    parent = np.empty(n, np.int32)
    for u in range(n):
        w = hop[u, 0]
        if is_dest[u]:
            w = -1
        else:
            for j in range(1, d):
                if hop[u, j] != w:
                    w = -1
                    break
        parent[u] = w
    root = np.full(n, -1, np.int32)
    depth = np.full(n, -1, np.int64)
    stack = np.empty(n, np.int32)
    for u in range(n):
        k = 0
        x = u
        while root[x] < 0 and parent[x] >= 0:  # up to a node already done, or a root
            stack[k] = x
            k += 1
            x = parent[x]
        if root[x] < 0:
            root[x] = x
            depth[x] = 0
        r = root[x]
        base = depth[x]
        for i in range(k - 1, -1, -1):
            base += 1
            root[stack[i]] = r
            depth[stack[i]] = base
    return parent, root, depth


def build_partition(rev: csr_matrix, dest: np.ndarray, min_len: int = 1) -> dict[str, np.ndarray]:
    """The cache of one partition (destination set ``dest``, sorted node ids).

    Returns arrays: ``cover`` (C, node ids), ``cov_row`` (n,) the row of each source's cover in
    the matrix (``-1 - k`` when it has a cover *set*, entry ``k`` of ``ov_ptr``), ``cov_d`` (n,)
    seconds to it, ``matrix`` (|C|, |D|) seconds from cover nodes to destinations, and the cover
    sets of forked sources ``ov_ptr``/``ov_row``/``ov_d``.
    """
    n = rev.shape[0]
    dist, hop = destination_trees(rev, dest)
    is_dest = np.zeros(n, dtype=np.bool_)
    is_dest[dest] = True
    parent, root, depth = forest(hop, is_dest)
    if min_len <= 1:
        cover = np.unique(root)
        cov_row = np.searchsorted(cover, root).astype(np.int32)
        # the root lies on u's path to every destination, the first one included
        cov_d = (dist[:, 0] - dist[root, 0]).astype(np.float32)
        ov = (np.zeros(1, np.int64), np.zeros(0, np.int32), np.zeros(0, np.float32))
    else:
        from starsplus.oracle.cover.fork import fork_covers

        cover, cov_row, cov_d, ov = fork_covers(dist, hop, dest, parent, root, depth, min_len)
    matrix = np.ascontiguousarray(dist[cover])
    return {"dest": dest.astype(np.int32), "cover": cover.astype(np.int32), "cov_row": cov_row,
            "cov_d": cov_d, "matrix": matrix, "ov_ptr": ov[0], "ov_row": ov[1], "ov_d": ov[2]}
