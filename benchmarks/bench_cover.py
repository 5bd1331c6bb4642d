"""Cover cache benchmark: size, build time and query speed against L, beside the full matrix.

Usage::

    python benchmarks/bench_cover.py manhattan [--sizes 100] [--L 1 2 3 4]
    python benchmarks/bench_cover.py dimacs-manhattan
    python benchmarks/bench_cover.py nyc --L 2          # the five boroughs of the DIMACS NY graph

For each L: build (both cores), the cache's size and mean cover-set size (lookups per query),
20,000 random pairs checked against scipy's Dijkstra, and the time of 2,000,000 random distance
lookups inside a numba loop (cache, and the full matrix when it fits) and of path queries.
Writes ``docs/figures/cover_vs_L_<network>.png`` and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit
from scipy.sparse.csgraph import dijkstra

from starsplus.datadir import data_dir
from starsplus.inputs.clip import clip_network, read_polygons
from starsplus.inputs.network import load_network
from starsplus.oracle.cover.build import reversed_graph
from starsplus.oracle.cover.store import build_cover_oracle
from starsplus.oracle.matrix import fits
from starsplus.oracle.query import shortest_path, travel_times, tt

ROOT = Path(__file__).resolve().parents[1]


def network(name: str):
    d = data_dir()
    if name == "manhattan":
        return load_network(d / "network" / "manhattan_wallar", "wallar")
    ny = load_network(d / "network" / "dimacs_ny" / "USA-road-d.NY.gr.gz", "dimacs")
    polys = d / "boundaries" / "borough.geojson.gz"
    if name == "dimacs-manhattan":
        return clip_network(ny, read_polygons(polys, ["Manhattan"]), name="dimacs-manhattan")
    if name == "nyc":
        return clip_network(ny, read_polygons(polys), name="dimacs-nyc", buffer_m=1000)
    if name == "dimacs-ny":
        return ny
    raise SystemExit(f"unknown network {name}")


@njit  # not cached: numba's cache would keep an old inlined copy of the package's lookup
def lookups(time_to, a, b):
    s = 0.0
    for i in range(a.shape[0]):
        s += tt(time_to, a[i], b[i])
    return s


def timed_lookups(time_to, a, b) -> float:
    """ns per lookup, steady state (a first pass compiles and faults the memory-mapped pages in)."""
    lookups(time_to, a, b)
    t = time.perf_counter()
    lookups(time_to, a, b)
    return (time.perf_counter() - t) / a.size * 1e9


def references(net, a: np.ndarray, b: np.ndarray) -> dict:
    """Side-by-side references: a Contraction Hierarchy (``ch-router``, RoutingKit; optional) and
    scipy's Dijkstra, per single distance query from Python."""
    out = {}
    n = net.n_nodes
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s, n)
    t = time.perf_counter()
    for x, y in zip(a[:30], b[:30]):
        dijkstra(rev, directed=True, indices=int(y))[int(x)]
    out["dijkstra_us"] = (time.perf_counter() - t) / 30 * 1e6
    try:
        import ch_router
    except ImportError:
        return out
    src = np.repeat(np.arange(n, dtype=np.uint32), np.diff(net.indptr))
    w = np.maximum(np.round(net.travel_time_s * 1000), 1).astype(np.uint32)  # milliseconds
    t = time.perf_counter()
    ch = ch_router.ContractionHierarchy.build(n, src, net.indices.astype(np.uint32), w)
    out["ch_build_s"] = time.perf_counter() - t
    q = ch_router.CHQuery(ch)
    t = time.perf_counter()
    for x, y in zip(a[:20000], b[:20000]):
        q.reset().add_source(int(x)).add_target(int(y)).run().get_distance()
    out["ch_query_us"] = (time.perf_counter() - t) / 20000 * 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("network")
    ap.add_argument("--sizes", type=int, nargs="+", default=[100])
    ap.add_argument("--L", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    net = network(args.network)
    n = net.n_nodes
    print(f"{net.name}: {n:,} nodes, {net.n_edges:,} edges; full matrix {n * n * 4 / 1e9:.2f} GB (times only)")
    rng = np.random.default_rng(0)
    a = rng.integers(0, n, 2_000_000)
    b = rng.integers(0, n, 2_000_000)
    src = rng.integers(0, n, 200)
    rev_dist = dijkstra(reversed_graph(net.indptr, net.indices, net.travel_time_s, n), directed=True,
                        indices=np.unique(src))  # to each of 200 targets, from everywhere
    targets = np.unique(src)
    qa = rng.integers(0, n, 20_000)
    qb = targets[rng.integers(0, targets.size, 20_000)]
    truth = rev_dist[np.searchsorted(targets, qb), qa]
    matrix_ns = None
    if fits(n, 4.0):
        from starsplus.oracle.matrix import build_oracle

        m = build_oracle(net)
        matrix_ns = timed_lookups(m.time_to, a, b)
        print(f"matrix: {m.nbytes / 1e6:,.0f} MB, lookup {matrix_ns:.1f} ns")
    ref = references(net, a, b)
    print("references:", {k: round(v, 2) for k, v in ref.items()}, flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.sizes:
            for L in args.L:
                t = time.perf_counter()
                orc = build_cover_oracle(net, Path(tmp) / f"s{size}-L{L}", partition_size=size, min_len=L,
                                         jobs=args.jobs)
                build = time.perf_counter() - t
                got = travel_times(orc.time_to, qa, qb)
                err = float(np.max(np.abs(got - truth) / np.maximum(truth, 1.0)))
                ns = timed_lookups(orc.time_to, a, b)
                shortest_path(orc.next_hop_to, 0, 1)
                t = time.perf_counter()
                hops = sum(shortest_path(orc.next_hop_to, int(x), int(y)).size for x, y in zip(a[:2000], b[:2000]))
                path_us = (time.perf_counter() - t) / 2000 * 1e6
                meta = orc.info
                rows.append((size, L, build, orc.nbytes / 1e9, meta["mean_cover_size"], meta["cover_nodes"] / n, err,
                             ns, path_us, hops / 2000))
                print(f"size {size} L {L}: build {build:.1f} s, {orc.nbytes / 1e9:.3f} GB, mean cover "
                      f"{meta['mean_cover_size']:.3f}, |C|/n {meta['cover_nodes'] / n:.2f}, max rel err {err:.1e}, "
                      f"lookup {ns:.1f} ns, path {path_us:.1f} us ({hops / 2000:.0f} nodes)", flush=True)
    print("\n| partition size | L | build s | cache GB | lookups/query | sum|C|/n | max rel. error | lookup ns | "
          "matrix lookup ns | path query us (nodes) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        mns = f"{matrix_ns:.1f}" if matrix_ns else "-"
        print(f"| {r[0]} | {r[1]} | {r[2]:.1f} | {r[3]:.3f} | {r[4]:.3f} | {r[5]:.2f} | {r[6]:.1e} | {r[7]:.1f} | "
              f"{mns} | {r[8]:.1f} ({r[9]:.0f}) |")
    if len(args.L) > 1:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.5))
        for size in args.sizes:
            sel = [r for r in rows if r[0] == size]
            ax1.plot([r[1] for r in sel], [r[3] for r in sel], "o-", label=f"partitions of {size}")
            ax2.plot([r[1] for r in sel], [r[4] for r in sel], "o-", label=f"partitions of {size}")
        ax1.set(xlabel="L (minimum sub-path length)", ylabel="cache size (GB)", title=net.name)
        ax2.set(xlabel="L (minimum sub-path length)", ylabel="mean cover-set size", title=net.name)
        for ax in (ax1, ax2):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        out = ROOT / "docs" / "figures" / f"cover_vs_L_{args.network}.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=120)
        print(f"figure: {out}")


if __name__ == "__main__":
    main()
