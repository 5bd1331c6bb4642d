"""The cache build's bucket-queue shortest paths: exact against scipy's Dijkstra, whatever the bucket width."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from starsplus.inputs.synthetic import manhattan_grid
from starsplus.oracle.cover.sssp import _pool, scratch, shortest_tree


def csr(n: int, edges: list[tuple[int, int, float]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    edges = sorted(edges)
    src = np.array([e[0] for e in edges], dtype=np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64)
    return indptr, np.array([e[1] for e in edges], np.int32), np.array([e[2] for e in edges], np.float64)


def check(n: int, edges, s: int, delta: float | None = None, pool: int | None = None) -> None:
    indptr, indices, weight = csr(n, edges)
    width, work = scratch(indptr, weight, delta)
    if pool is not None:
        work[3:5] = _pool(pool)
    dist = np.empty(n, np.float32)
    hop = np.empty(n, np.int32)
    shortest_tree(indptr, indices, weight, s, width, dist, hop, work)
    # the reference: scipy on the fastest of parallel edges
    best: dict[tuple[int, int], float] = {}
    for u, v, w in edges:
        best[u, v] = min(w, best.get((u, v), np.inf))
    m = csr_matrix(([w for w in best.values()], ([k[0] for k in best], [k[1] for k in best])), shape=(n, n))
    ref = dijkstra(m, indices=s)
    np.testing.assert_allclose(dist, ref, rtol=1e-6, atol=1e-6)
    assert (hop[np.isinf(ref)] == -1).all() and hop[s] == s
    for v in np.flatnonzero(np.isfinite(ref) & (np.arange(n) != s)):  # the previous node ends a shortest path
        u = hop[v]
        assert abs(ref[u] + best[int(u), int(v)] - ref[v]) <= 1e-9 * max(1.0, ref[v])


@st.composite
def graphs(draw):
    n = draw(st.integers(1, 40))
    # times in tenths of a second (ratios of whole numbers: the case that once aliased a bucket), or any float
    w = st.one_of(st.integers(0, 60).map(lambda k: k / 10.0), st.floats(0.0, 500.0, allow_nan=False))
    node = st.integers(0, n - 1)
    edges = draw(st.lists(st.tuples(node, node, w), max_size=4 * n))
    return n, edges, draw(node), draw(st.one_of(st.none(), st.floats(0.01, 1000.0)))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graphs())
def test_exact_on_random_graphs_for_any_bucket_width(g):
    n, edges, s, delta = g
    check(n, edges, s, delta)


def test_max_over_median_an_integer_does_not_alias_a_bucket():
    """Median 0.8 s, longest 2.4 s: 2.4 / 0.8 rounds to 2.9999999999999996 (a reviewer's case)."""
    edges, n = [], 0
    for i in range(40):
        a, leaf, nxt = n, n + 1, n + 2
        edges += [(a, nxt, 0.8), (a, leaf, 2.4), (leaf, nxt, 0.2)]
        n += 2
    n += 1
    check(n, edges, 0)


def test_a_tiny_entry_pool_grows():
    net = manhattan_grid(6, 10)
    src = np.repeat(np.arange(net.n_nodes), np.diff(net.indptr))
    edges = list(zip(src.tolist(), net.indices.tolist(), net.travel_time_s.tolist()))
    check(net.n_nodes, edges, 3, pool=1)
    check(net.n_nodes, edges, 3, delta=1e-3)  # narrow buckets: heap order
    check(net.n_nodes, edges, 3, delta=1e6)  # one bucket: label-correcting
