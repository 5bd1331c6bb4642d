"""One-to-all shortest paths, the cache build's hot loop: the bucket queue, one source or many at once, against scipy.

Usage::

    python benchmarks/bench_sssp.py [CONFIG] [--trees 256] [--k 1 8 32]     # default: dimacs_ny

Times ``--trees`` shortest-path trees on the reversed graph (as the build does) towards the first
destinations of a middle-sized cover partition (k-means regions of ``network.cache_partition_size``
nodes, as the build makes them), with :func:`starsplus.oracle.cover.sssp.bucket_trees` searching
``k`` of them together (after one warm-up call) and with ``scipy.sparse.csgraph.dijkstra`` (with
predecessors, as the build needs), checks the distances agree exactly, and prints milliseconds per
tree (and the time the network took to load).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.sparse.csgraph import dijkstra

from starsplus.config import load_config
from starsplus.oracle.cover.build import reversed_graph
from starsplus.oracle.cover.partition import groups, spatial_partition
from starsplus.oracle.cover.sssp import scratch, shortest_trees
from starsplus.sim.pipeline import load_network_of


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", default="dimacs_ny")
    ap.add_argument("--trees", type=int, default=256)
    ap.add_argument("--k", type=int, nargs="+", default=[1, 8, 32])
    args = ap.parse_args()
    cfg, base = load_config(args.config)
    t0 = time.perf_counter()
    net = load_network_of(cfg, base)
    load_s = time.perf_counter() - t0  # the network load (parse, clean, CSR), once a unit test's time limit
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s.astype(np.float64), net.n_nodes)
    n = net.n_nodes
    indptr, indices, weight = rev.indptr.astype(np.int64), rev.indices.astype(np.int32), rev.data.astype(np.float64)
    delta, work = scratch(indptr, weight)
    parts = groups(spatial_partition(net, cfg.network.cache_partition_size))
    part = sorted(parts, key=len)[len(parts) // 2]
    sources = part[:args.trees].astype(np.int64)
    ref, _ = dijkstra(rev, directed=True, indices=sources[:1], return_predecessors=True)  # warm up
    t0 = time.perf_counter()
    ref, _ = dijkstra(rev, directed=True, indices=sources, return_predecessors=True)
    scipy_ms = (time.perf_counter() - t0) / sources.size * 1e3
    rows = [("scipy Dijkstra", scipy_ms)]
    for k in args.k:
        lab, hop = np.empty((n, k)), np.empty((n, k), np.int32)
        shortest_trees(indptr, indices, weight, sources[:k], delta, lab, hop, work)  # compile / warm up
        t0 = time.perf_counter()
        for j0 in range(0, sources.size, k):
            src = sources[j0:j0 + k]
            la, ho = (lab, hop) if src.size == k else (np.empty((n, src.size)), np.empty((n, src.size), np.int32))
            shortest_trees(indptr, indices, weight, src, delta, la, ho, work)
        ms = (time.perf_counter() - t0) / sources.size * 1e3
        assert np.array_equal(la.T, ref[j0:j0 + src.size]), "bucket queue and scipy disagree"
        rows.append((f"bucket queue, {k} source(s) per search", ms))
    print(f"{net.name}: {n:,} nodes, {rev.nnz:,} arcs, loaded in {load_s:.1f} s; bucket width {delta:.2f} s, "
          f"{work[1].size} buckets")
    print("| method | ms per tree |\n|---|---|")
    for name, ms in rows:
        print(f"| {name} | {ms:.2f} |")


if __name__ == "__main__":
    main()
