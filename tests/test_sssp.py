"""The cache build's bucket-queue shortest paths: exact against scipy's Dijkstra, whatever the bucket width
and however many sources are searched together."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from starsplus.inputs.synthetic import manhattan_grid
from starsplus.oracle.cover.sssp import _pool, scratch, shortest_trees


def csr(n: int, edges: list[tuple[int, int, float]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    edges = sorted(edges)
    src = np.array([e[0] for e in edges], dtype=np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64)
    return indptr, np.array([e[1] for e in edges], np.int32), np.array([e[2] for e in edges], np.float64)


def check(n: int, edges, sources, delta: float | None = None, pool: int | None = None,
          buckets: int | None = None) -> None:
    indptr, indices, weight = csr(n, edges)
    width, work = scratch(indptr, weight, delta)
    if pool is not None:
        work[2:4] = _pool(pool)
    if buckets is not None:
        work[1] = np.empty(buckets, np.int64)
    sources = np.atleast_1d(np.asarray(sources, np.int64))
    lab = np.empty((n, sources.size))
    hop = np.empty((n, sources.size), np.int32)
    shortest_trees(indptr, indices, weight, sources, width, lab, hop, work)
    # the reference: scipy on the fastest of parallel edges
    best: dict[tuple[int, int], float] = {}
    for u, v, w in edges:
        best[u, v] = min(w, best.get((u, v), np.inf))
    m = csr_matrix(([w for w in best.values()], ([k[0] for k in best], [k[1] for k in best])), shape=(n, n))
    for i, s in enumerate(sources):
        ref = dijkstra(m, indices=int(s))
        np.testing.assert_allclose(lab[:, i], ref, rtol=1e-9, atol=1e-9)
        assert (hop[np.isinf(ref), i] == -1).all() and hop[s, i] == s
        for v in np.flatnonzero(np.isfinite(ref) & (np.arange(n) != s)):  # the previous node ends a shortest path
            u = hop[v, i]
            assert abs(ref[u] + best[int(u), int(v)] - ref[v]) <= 1e-9 * max(1.0, ref[v])


@st.composite
def graphs(draw):
    n = draw(st.integers(1, 40))
    # times in tenths of a second (ratios of whole numbers: the case that once aliased a bucket), or any float
    w = st.one_of(st.integers(0, 60).map(lambda k: k / 10.0), st.floats(0.0, 500.0, allow_nan=False))
    node = st.integers(0, n - 1)
    edges = draw(st.lists(st.tuples(node, node, w), max_size=4 * n))
    sources = draw(st.lists(node, min_size=1, max_size=6))  # repeats too
    return n, edges, sources, draw(st.one_of(st.none(), st.floats(0.01, 1000.0)))


@pytest.mark.slow
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graphs())
def test_exact_on_random_graphs_for_any_bucket_width_and_sources(g):
    n, edges, sources, delta = g
    check(n, edges, sources, delta)


def test_max_over_median_an_integer_does_not_alias_a_bucket():
    """Median 0.8 s, longest 2.4 s: 2.4 / 0.8 rounds to 2.9999999999999996 (a reviewer's case)."""
    edges, n = [], 0
    for i in range(40):
        a, leaf, nxt = n, n + 1, n + 2
        edges += [(a, nxt, 0.8), (a, leaf, 2.4), (leaf, nxt, 0.2)]
        n += 2
    n += 1
    check(n, edges, 0)
    check(n, edges, [0, 40, 80])


def test_a_tiny_entry_pool_and_too_few_buckets_grow():
    net = manhattan_grid(6, 10)
    src = np.repeat(np.arange(net.n_nodes), np.diff(net.indptr))
    edges = list(zip(src.tolist(), net.indices.tolist(), net.travel_time_s.tolist()))
    far = [3, net.n_nodes - 1]  # labels of one node that differ by the grid's diameter
    check(net.n_nodes, edges, 3, pool=1)
    check(net.n_nodes, edges, far, pool=1)
    check(net.n_nodes, edges, far, delta=1e-3, buckets=2)  # aliasing: the buckets double
    check(net.n_nodes, edges, 3, delta=1e-3)  # narrow buckets: heap order
    check(net.n_nodes, edges, far, delta=1e6)  # one bucket: label-correcting
