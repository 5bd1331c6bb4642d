"""One-to-all shortest paths for the cache build: a bucket queue (Dial / delta-stepping), many sources at once.

The cover cache needs one full shortest-path tree per node of the network (every destination
of every partition), so this is the build's hot loop: 264,346 trees on DIMACS NY. scipy's
Dijkstra (Fibonacci heap) and a numba binary heap both take ~46-48 ms per tree there, a
one-source bucket queue ~22-30 ms; this kernel grows the trees of ``k`` sources together
(the destinations of one partition, close to each other) in ~3 ms per tree, with exactly the
same distances.

Each node holds ``k`` labels, one per source, side by side (``(n, k)``: the ``k`` labels of a
node share its cache lines, and scanning a node relaxes all of them along each edge, so the
graph and the labels are read once for ``k`` trees). The memory traffic of a search over a
264k-node graph, not the arithmetic, is what a tree costs, hence the gain. The trees of nearby
sources settle their nodes at nearly the same times, so a node is scanned 1.4-1.8 times, not
``k`` times.

Buckets of width ``delta`` seconds hold the nodes to scan; a node waits in the bucket of its
smallest label that improved since it was last scanned. The current bucket is scanned until it
is empty, re-scanning a node whose labels improve again (label-correcting), and a node that
improves after its scan is queued again. Every improvement lands in the current bucket or a
later one (it extends an improved label of a node of the current bucket), so the search is
label-correcting with a queue: exact for any ``delta > 0``, any ``k`` and any non-negative
weights; ``delta`` and the order only decide how many re-scans it takes. The buckets are
circular; a relaxation may land further ahead than ``max weight / delta`` (the labels of one
node differ by the distance between sources), in which case the kernel says so and
:func:`shortest_trees` retries with twice the buckets. Entries are recycled through a free list;
stale ones (a node that moved to an earlier bucket) wait in later buckets, so the pool can run
out: the kernel then says so and the wrapper retries with twice the pool.

Labels are float64 sums of the edge times, so with the networks' quantized times (whole
2^-10 s) they are exact and the same whatever the order of the search. Which of two equally
short paths a tree takes (its previous node, ``hop``) may differ from a one-source search: either
is a shortest-path tree.
"""

from __future__ import annotations

import numpy as np

from starsplus._compile.cache import njit

OK, OUT_OF_ENTRIES, ALIASED = 0, 1, 2  #: what :func:`bucket_trees` returns
SOURCES_PER_SEARCH = 32  #: ``k`` of the build: 2.9 ms per tree on DIMACS NY (16: 3.4 ms, 64: slower)
WIDTH_OVER_MEDIAN = 4.0  #: default bucket width, in median edge times (1-2x: more buckets, as fast)


@njit(cache=True)
def bucket_trees(indptr, indices, weight, sources, delta, lab, hop, bkt, head, e_node, e_next):
    """Shortest times from each of ``sources`` on a CSR graph, side by side.

    Returns :data:`OK`, :data:`OUT_OF_ENTRIES` (the entry pool was too small; the outputs are
    then incomplete) or :data:`ALIASED` (a relaxation landed a full circle of buckets ahead).

    Parameters
    ----------
    indptr, indices, weight : arrays
        The graph (CSR, weights in seconds, >= 0; on the *reversed* graph the previous node is
        the next hop towards the source).
    sources : int64 (k,)
    delta : float
        Bucket width (seconds), > 0.
    lab : float64 (n, k), hop : int32 (n, k)
        Outputs: ``lab[v, i]`` seconds from ``sources[i]`` to ``v`` (``inf`` if unreachable) and
        the previous node on that path (``hop[s_i, i] = s_i``; -1 if unreachable).
    bkt : int64 (n,), head : int64 (n_buckets,), e_node : int32 (p,), e_next : int64 (p,)
        Scratch, reused between calls (see :func:`scratch`).
    """
    n = indptr.shape[0] - 1
    k = sources.shape[0]
    nb = head.shape[0]
    for v in range(n):
        bkt[v] = -1
        for i in range(k):
            lab[v, i] = np.inf
            hop[v, i] = -1
    for b in range(nb):
        head[b] = -1
    inv = 1.0 / delta
    n_e = 0
    free = -1
    pending = 0
    for i in range(k):
        s = sources[i]
        lab[s, i] = 0.0
        hop[s, i] = s
        if bkt[s] != 0:
            if n_e >= e_node.shape[0]:
                return OUT_OF_ENTRIES
            bkt[s] = 0
            e_node[n_e] = s
            e_next[n_e] = head[0]
            head[0] = n_e
            n_e += 1
            pending += 1
    cur = 0  # absolute bucket number; its slot is cur % nb
    while pending > 0:
        b = cur % nb
        while head[b] >= 0:
            e = head[b]
            head[b] = e_next[e]
            u = e_node[e]
            e_next[e] = free  # recycle the entry
            free = e
            pending -= 1
            if bkt[u] != cur:
                continue  # stale: u moved to an earlier bucket and was scanned there
            bkt[u] = -2 - cur  # scanned; queued again if it improves
            for kk in range(indptr[u], indptr[u + 1]):
                v = indices[kk]
                w = weight[kk]
                best = np.inf
                for i in range(k):
                    nd = lab[u, i] + w
                    if nd < lab[v, i]:
                        lab[v, i] = nd
                        hop[v, i] = u
                        if nd < best:
                            best = nd
                if best == np.inf:
                    continue
                nbk = int(best * inv)
                bv = bkt[v]
                if bv >= 0 and bv <= nbk:
                    continue  # already waiting, in that bucket or an earlier one
                if nbk - cur >= nb:
                    return ALIASED
                bkt[v] = nbk
                if free >= 0:
                    f = free
                    free = e_next[f]
                else:
                    if n_e >= e_node.shape[0]:
                        return OUT_OF_ENTRIES
                    f = n_e
                    n_e += 1
                q = nbk % nb
                e_node[f] = v
                e_next[f] = head[q]
                head[q] = f
                pending += 1
        cur += 1
    return OK


def scratch(indptr: np.ndarray, weight: np.ndarray, delta: float | None = None) -> tuple[float, list[np.ndarray]]:
    """The bucket width (default: :data:`WIDTH_OVER_MEDIAN` median edge times, seconds) and the
    scratch arrays of :func:`bucket_trees` for it (``[bkt, head, e_node, e_next]``)."""
    n, m = indptr.size - 1, weight.size
    if m and float(weight.min()) < 0:
        raise ValueError("shortest paths need non-negative edge times")
    wmax = float(weight.max()) if m else 0.0
    if delta is None:
        delta = WIDTH_OVER_MEDIAN * float(np.median(weight)) if m else 1.0
    # at most a million buckets (a tiny median, denormal even, would ask for more than memory holds)
    delta = max(float(delta), wmax / 1e6, 1e-9)
    delta = delta if delta > 0 else 1.0
    n_buckets = max(int(wmax * (1.0 / delta)) + 3, 1024)
    return delta, [np.empty(n, np.int64), np.empty(n_buckets, np.int64), *_pool(2 * (n + m) + 1)]


def _pool(k: int) -> tuple[np.ndarray, np.ndarray]:
    return np.empty(k, np.int32), np.empty(k, np.int64)


def shortest_trees(indptr, indices, weight, sources: np.ndarray, delta: float, lab: np.ndarray, hop: np.ndarray,
                   work: list) -> None:
    """:func:`bucket_trees` into ``lab`` / ``hop`` (``(n, len(sources))``), growing the buckets or the
    entry pool in ``work`` (the list from :func:`scratch`) until they suffice."""
    sources = np.asarray(sources, np.int64)
    while True:
        status = bucket_trees(indptr, indices, weight, sources, delta, lab, hop, *work)
        if status == OK:
            return
        if status == ALIASED:
            work[1] = np.empty(2 * work[1].size, np.int64)
        else:
            work[2:4] = _pool(2 * work[2].size)


@njit(cache=True)
def store_columns(lab, hop, dist_t, hop_t, j0):
    """Columns ``j0 .. j0 + k`` of the ``(n, |D|)`` tables from one search's labels (float32) and hops."""
    n, k = lab.shape
    for v in range(n):
        for i in range(k):
            dist_t[v, j0 + i] = np.float32(lab[v, i])
            hop_t[v, j0 + i] = hop[v, i]
