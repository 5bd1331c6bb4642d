"""One-to-all shortest paths, the cache build's hot loop: the bucket queue against scipy's Dijkstra.

Usage::

    python benchmarks/bench_sssp.py [CONFIG] [--trees 40]     # default: dimacs_ny

Times ``--trees`` shortest-path trees on the reversed graph (as the build does) from evenly spread
nodes, with :func:`starsplus.oracle.cover.sssp.bucket_sssp` (after one warm-up call) and with
``scipy.sparse.csgraph.dijkstra`` (with predecessors, as the build needs), checks the distances
agree, and prints milliseconds per tree (and the time the network took to load).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.sparse.csgraph import dijkstra

from starsplus.config import load_config
from starsplus.oracle.cover.build import reversed_graph
from starsplus.oracle.cover.sssp import scratch, shortest_tree
from starsplus.sim.pipeline import load_network_of


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", default="dimacs_ny")
    ap.add_argument("--trees", type=int, default=40)
    args = ap.parse_args()
    cfg, base = load_config(args.config)
    t0 = time.perf_counter()
    net = load_network_of(cfg, base)
    load_s = time.perf_counter() - t0  # the network load (parse, clean, CSR), once a unit test's time limit
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s.astype(np.float64), net.n_nodes)
    n = net.n_nodes
    indptr, indices, weight = rev.indptr.astype(np.int64), rev.indices.astype(np.int32), rev.data.astype(np.float64)
    delta, work = scratch(indptr, weight)
    sources = np.linspace(0, n - 1, args.trees).astype(np.int64)
    dist = np.empty((sources.size, n), np.float32)
    hop = np.empty((sources.size, n), np.int32)
    shortest_tree(indptr, indices, weight, int(sources[0]), delta, dist[0], hop[0], work)  # compile / warm up
    t0 = time.perf_counter()
    for j, s in enumerate(sources):
        shortest_tree(indptr, indices, weight, int(s), delta, dist[j], hop[j], work)
    bucket_ms = (time.perf_counter() - t0) / sources.size * 1e3
    t0 = time.perf_counter()
    ref, _ = dijkstra(rev, directed=True, indices=sources, return_predecessors=True)
    scipy_ms = (time.perf_counter() - t0) / sources.size * 1e3
    err = float(np.max(np.abs(dist - ref) / np.maximum(ref, 1.0)))
    print(f"{net.name}: {n:,} nodes, {rev.nnz:,} arcs, loaded in {load_s:.1f} s; bucket width {delta:.2f} s, "
          f"{work[2].size} buckets")
    print(f"| method | ms per tree |\n|---|---|\n| bucket queue (numba) | {bucket_ms:.1f} |\n"
          f"| scipy Dijkstra | {scipy_ms:.1f} |\nmax relative difference {err:.1e}")


if __name__ == "__main__":
    main()
