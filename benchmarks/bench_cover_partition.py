"""Where one cover-cache partition's build time goes: the trees, the forest, the forking, the hitting set.

Usage::

    python benchmarks/bench_cover_partition.py [CONFIG] [--partition I]     # default: dimacs_ny, a middle one

Partitions the network as the build does (k-means regions of ``network.cache_partition_size``
nodes), takes the partition of median size (or ``--partition``), and times each step of
:func:`starsplus.oracle.cover.build.build_partition` on it, after a warm-up that compiles the
kernels: the shortest-path trees twice (the first call of a process pays for its new tables'
pages, as a build worker's first partition does), the forest, then the forking's leaves, sets and
greedy hitting set (``network.cache_min_len``), and the cover matrix.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from starsplus.config import load_config
from starsplus.oracle.cover import fork
from starsplus.oracle.cover.build import destination_trees, forest, search_graph
from starsplus.oracle.cover.partition import groups, spatial_partition
from starsplus.sim.pipeline import load_network_of


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default="dimacs_ny")
    ap.add_argument("--partition", type=int)
    a = ap.parse_args()
    cfg, base = load_config(a.config)
    net = load_network_of(cfg, base)
    n = net.n_nodes
    dests = groups(spatial_partition(net, cfg.network.cache_partition_size))
    sizes = np.array([d.size for d in dests])
    i = a.partition if a.partition is not None else int(np.argsort(sizes, kind="stable")[sizes.size // 2])
    dest = dests[i]
    rev = search_graph(net.indptr, net.indices, net.travel_time_s.astype(np.float64), n)
    need = cfg.network.cache_min_len - 1
    steps: list[tuple[str, float]] = []

    def timed(name, f, *args):
        t0 = time.perf_counter()
        out = f(*args)
        steps.append((name, time.perf_counter() - t0))
        return out

    # warm-up on two destinations: compiles every kernel
    d2, h2 = destination_trees(rev, dest[:2])
    is_dest = np.zeros(n, np.bool_)
    is_dest[dest] = True
    p2, r2, dp2 = forest(h2, is_dest)
    fork.fork_covers(d2, h2, dest[:2], p2, r2, dp2, need + 1)
    timed("trees (first call: new pages)", destination_trees, rev, dest)
    dist, hop = timed("trees", destination_trees, rev, dest)
    parent, root, depth = timed("forest", forest, hop, is_dest)
    first, count, lp, ln, ld = timed("forking: leaves", fork._all_leaves, hop, dest.astype(np.int64), root, need)
    ptr, items, _, _ = timed("forking: sets", fork._sets, parent, root, depth, need, first, count, lp, ln)
    chosen = timed("greedy hitting set", fork.greedy_hitting_set, ptr, items, n)
    cover = np.flatnonzero(chosen)
    timed("cover matrix", lambda: np.ascontiguousarray(dist[cover]))
    print(f"{net.name}: partition {i} of {len(dests)}, {dest.size} destinations, {n:,} nodes, L = {need + 1}, "
          f"{cover.size:,} cover nodes")
    print("| step | s |\n|---|---|")
    for name, s in steps:
        print(f"| {name} | {s:.2f} |")
    print(f"| trees, per tree | {steps[1][1] / dest.size * 1e3:.2f} ms |")


if __name__ == "__main__":
    main()
