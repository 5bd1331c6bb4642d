"""One-to-all shortest paths for the cache build: a bucket queue (Dial / delta-stepping, serial).

The cover cache needs one full shortest-path tree per node of the network (every destination
of every partition), so this is the build's hot loop: 264,346 trees on DIMACS NY. scipy's
Dijkstra (Fibonacci heap) and a numba binary heap both take ~46-48 ms per tree there; this
bucket queue takes ~22 ms, exactly the same distances.

Buckets of width ``delta`` seconds hold the nodes whose tentative time falls in them. The
current bucket is scanned until it is empty, re-scanning a node whose time improves again
(label-correcting inside a bucket), so when it empties its nodes are final: the result is exact
for any ``delta > 0`` and any non-negative weights; ``delta`` only trades heap-like order for
re-scans. The buckets are circular (``max weight / delta + 2`` of them) and entries are
recycled through a free list, so the memory is ``O(n + m)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def bucket_sssp(indptr, indices, weight, s, delta, dist_out, hop_out, d, bkt, head, e_node, e_next):
    """Shortest times from ``s`` on a CSR graph into ``dist_out`` (float32) and the previous node into ``hop_out``.

    Parameters
    ----------
    indptr, indices, weight : arrays
        The graph (CSR; on the *reversed* graph the previous node is the next hop towards ``s``).
    s : int
    delta : float
        Bucket width (seconds), > 0.
    dist_out : float32 (n,), hop_out : int32 (n,)
        Outputs; ``hop_out[s] = s``; unreachable nodes get ``inf`` and -1.
    d : float64 (n,), bkt : int64 (n,), head : int64 (n_buckets,), e_node : int32 (n + m + 1,), e_next : int64 (same)
        Scratch, reused between calls (see :func:`scratch`).
    """
    n = indptr.shape[0] - 1
    nb = head.shape[0]
    for i in range(n):
        d[i] = np.inf
        bkt[i] = -1
        hop_out[i] = -1
    for b in range(nb):
        head[b] = -1
    inv = 1.0 / delta
    d[s] = 0.0
    hop_out[s] = s
    e_node[0] = s
    e_next[0] = -1
    head[0] = 0
    n_e = 1
    free = -1
    bkt[s] = 0
    cur = 0  # absolute bucket number; its slot is cur % nb
    pending = 1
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
            bkt[u] = -2 - cur  # scanned; pushed again if it improves
            du = d[u]
            for k in range(indptr[u], indptr[u + 1]):
                v = indices[k]
                nd = du + weight[k]
                if nd < d[v]:
                    d[v] = nd
                    hop_out[v] = u
                    nbk = int(nd * inv)
                    if bkt[v] == nbk:
                        continue  # already waiting in that bucket
                    bkt[v] = nbk
                    if free >= 0:
                        f = free
                        free = e_next[f]
                    else:
                        f = n_e
                        n_e += 1
                    q = nbk % nb
                    e_node[f] = v
                    e_next[f] = head[q]
                    head[q] = f
                    pending += 1
        cur += 1
    for i in range(n):
        dist_out[i] = d[i]


def scratch(indptr: np.ndarray, weight: np.ndarray) -> tuple[float, tuple[np.ndarray, ...]]:
    """The bucket width (the median edge time, seconds) and the scratch arrays of :func:`bucket_sssp`."""
    n, m = indptr.size - 1, weight.size
    if m and float(weight.min()) < 0:
        raise ValueError("shortest paths need non-negative edge times")
    delta = float(np.median(weight)) if m else 1.0
    delta = delta if delta > 0 else 1.0
    n_buckets = int(float(weight.max()) / delta) + 2 if m else 2
    return delta, (np.empty(n), np.empty(n, np.int64), np.empty(n_buckets, np.int64),
                   np.empty(n + m + 1, np.int32), np.empty(n + m + 1, np.int64))
