"""One-to-all shortest paths for the cache build: a bucket queue (Dial / delta-stepping, serial).

The cover cache needs one full shortest-path tree per node of the network (every destination
of every partition), so this is the build's hot loop: 264,346 trees on DIMACS NY. scipy's
Dijkstra (Fibonacci heap) and a numba binary heap both take ~46-48 ms per tree there; this
bucket queue takes ~22 ms, exactly the same distances.

Buckets of width ``delta`` seconds hold the nodes whose tentative time falls in them. The
current bucket is scanned until it is empty, re-scanning a node whose time improves again
(label-correcting inside a bucket), so when it empties its nodes are final: the result is exact
for any ``delta > 0`` and any non-negative weights; ``delta`` only trades heap-like order for
re-scans. The buckets are circular: a relaxation lands at most ``max weight / delta + 1``
buckets ahead, so ``max weight / delta + 3`` slots (one spare for floating-point rounding) never
alias the slot being emptied. Entries are recycled through a free list; stale ones (a node that
improved into an earlier bucket) wait in later buckets, so the pool can run out on adversarial
graphs: the kernel then says so and :func:`shortest_tree` retries with twice the pool.
"""

from __future__ import annotations

import numpy as np

from starsplus._jitcache import njit

OK, OUT_OF_ENTRIES, ALIASED = 0, 1, 2  #: what :func:`bucket_sssp` returns


@njit(cache=True)
def bucket_sssp(indptr, indices, weight, s, delta, dist_out, hop_out, d, bkt, head, e_node, e_next):
    """Shortest times from ``s`` on a CSR graph into ``dist_out`` (float32) and the previous node into ``hop_out``.

    Returns :data:`OK`, or :data:`OUT_OF_ENTRIES` when the entry pool was too small (the outputs
    are then incomplete), or :data:`ALIASED` if a relaxation landed a full circle of buckets ahead
    (impossible with the bucket count of :func:`scratch`).

    Parameters
    ----------
    indptr, indices, weight : arrays
        The graph (CSR; on the *reversed* graph the previous node is the next hop towards ``s``).
    s : int
    delta : float
        Bucket width (seconds), > 0.
    dist_out : float32 (n,), hop_out : int32 (n,)
        Outputs; ``hop_out[s] = s``; unreachable nodes get ``inf`` and -1.
    d : float64 (n,), bkt : int64 (n,), head : int64 (n_buckets,), e_node : int32 (k,), e_next : int64 (k,)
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
    for i in range(n):
        dist_out[i] = d[i]
    return OK


def scratch(indptr: np.ndarray, weight: np.ndarray, delta: float | None = None) -> tuple[float, list[np.ndarray]]:
    """The bucket width (default: the median edge time, seconds) and the scratch arrays of
    :func:`bucket_sssp` for it (the bucket count depends on the width)."""
    n, m = indptr.size - 1, weight.size
    if m and float(weight.min()) < 0:
        raise ValueError("shortest paths need non-negative edge times")
    wmax = float(weight.max()) if m else 0.0
    if delta is None:
        delta = float(np.median(weight)) if m else 1.0
    # at most a million buckets (a tiny median, denormal even, would ask for more than memory holds)
    delta = max(float(delta), wmax / 1e6, 1e-9)
    delta = delta if delta > 0 else 1.0
    n_buckets = int(wmax * (1.0 / delta)) + 3
    return delta, [np.empty(n), np.empty(n, np.int64), np.empty(n_buckets, np.int64), *_pool(n + m + 1)]


def _pool(k: int) -> tuple[np.ndarray, np.ndarray]:
    return np.empty(k, np.int32), np.empty(k, np.int64)


def shortest_tree(indptr, indices, weight, s: int, delta: float, dist_out, hop_out, work: list) -> None:
    """:func:`bucket_sssp` into ``dist_out`` / ``hop_out``, growing the entry pool in ``work``
    (the list from :func:`scratch`) until it suffices."""
    while True:
        status = bucket_sssp(indptr, indices, weight, s, delta, dist_out, hop_out, *work)
        if status == OK:
            return
        if status == ALIASED:
            raise RuntimeError("bucket queue aliasing: the bucket count is too small")
        work[3:5] = _pool(2 * work[3].size)
