"""The shortest-path cover cache (:mod:`starsplus.oracle.cover`): exact distances, paths, the hitting set, the oracle.

* Exactness: every pair ``cover_tt(c, a, b)`` equals the all-pairs matrix on synthetic grids (unique
  shortest paths, and a variant with rounded times, full of ties), for ``L`` = 1, 2, 3 and several
  partition sizes; and, by hypothesis, on random small strongly connected multigraphs (a Hamiltonian
  cycle plus random edges: ties, parallel edges, self-loops) with arbitrary partitions and ``L`` 1..4,
  against an independent Floyd-Warshall.
* Paths: following ``next_hop`` on the cache gives valid paths whose time is the distance.
* The greedy hitting set hits every set, is within ``H(max frequency)`` of the brute-force minimum,
  and on the root paths of a forest (``L = 1``) picks exactly the roots (so ``L = 1`` needs no greedy).
* The oracle: build, save, memory-mapped reload, ``auto``, resuming an interrupted build.
* Simulations on the cover oracle pass the audit (RP, meeting points, ILP).
* The real Manhattan network (skipped without the data): exact on 20,000 random pairs, smaller than
  the matrix.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import require
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

from starsplus.audit.runner import audit_run
from starsplus.config import load_config
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.oracle.cover.build import (
    build_partition,
    destination_trees,
    forest,
    reversed_graph,
)
from starsplus.oracle.cover.cache import (
    CoverArrays,
    CoverHops,
    SourceCover,
    assemble,
    kernel_view,
    mean_cover_size,
    nbytes,
)
from starsplus.oracle.cover.fork import greedy_hitting_set
from starsplus.oracle.cover.partition import groups, spatial_partition
from starsplus.oracle.cover.store import CoverOracle
from starsplus.oracle.matrix import (
    MatrixOracle,
    compute_matrices,
    matrix_bytes,
    network_key,
)
from starsplus.oracle.query import next_hop, path_length, shortest_path, travel_times
from starsplus.oracle.select import make_oracle
from starsplus.run.scenario import run_scenario
from starsplus.sim.pipeline import load_inputs
from starsplus.types import Network

EXAMPLE = "manhattan_sunday"  # a built-in scenario (src/starsplus/scenarios/)
ATOL, RTOL = 1e-3, 1e-5

# numba's pedantic IR check on the inlined cover lookup (see starsplus.oracle.matrix), raised while compiling
pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaIRAssumptionWarning")


# ---------------------------------------------------------------------------------------------- helpers


def make_net(n: int, edges: list[tuple[int, int, float, float]]) -> Network:
    """A CSR network from ``(u, v, travel time s, length m)`` edges, kept as given (parallel edges too)."""
    edges = sorted(edges, key=lambda e: (e[0], e[1]))
    src = np.array([e[0] for e in edges], dtype=np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64)
    rng = np.random.default_rng(n)
    return Network(
        name="test", node_ids=np.arange(n, dtype=np.int64), lat=40.75 + 1e-2 * rng.random(n),
        lon=-73.99 + 1e-2 * rng.random(n), indptr=indptr, indices=np.array([e[1] for e in edges], dtype=np.int32),
        length_m=np.array([e[3] for e in edges], dtype=np.float64),
        travel_time_s=np.array([e[2] for e in edges], dtype=np.float64),
    )


def edge_min(net: Network) -> np.ndarray:
    """``W[u, v]``: the fastest edge u -> v (inf if none, 0 on the diagonal)."""
    n = net.n_nodes
    w = np.full((n, n), np.inf)
    np.minimum.at(w, (net.edge_sources, net.indices), net.travel_time_s)
    np.fill_diagonal(w, 0.0)
    return w


def floyd_warshall(net: Network) -> np.ndarray:
    """``D[a, b]``, the shortest time a -> b, independently of scipy and of the cache."""
    d = edge_min(net)
    for k in range(net.n_nodes):
        d = np.minimum(d, d[:, k:k + 1] + d[k:k + 1, :])
    return d


def build_cache(net: Network, labels: np.ndarray, min_len: int) -> CoverArrays:
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s, net.n_nodes)
    return assemble([build_partition(rev, dest, min_len) for dest in groups(np.asarray(labels))], net.n_nodes)


def build_source_cache(net: Network, labels: np.ndarray, min_len: int) -> SourceCover:
    """The symmetrical version: partitions of sources, built on the reversed graph's reverse."""
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s, net.n_nodes)
    fwd = reversed_graph(rev.indptr, rev.indices, rev.data, net.n_nodes)
    parts = [build_partition(fwd, dest, min_len) for dest in groups(np.asarray(labels))]
    return SourceCover(kernel_view(assemble(parts, net.n_nodes)), net.n_nodes)


def all_pairs(c, n: int) -> np.ndarray:
    """``got[a, b] = tt(a, b)`` from the cache, every pair."""
    a, b = np.meshgrid(np.arange(n, dtype=np.int64), np.arange(n, dtype=np.int64), indexing="ij")
    return travel_times(c, a.ravel(), b.ravel()).reshape(n, n)


def check_structure(c: CoverArrays, n: int, min_len: int) -> None:
    k = c.m_off.size
    assert c.part.shape == (n,) and c.col.shape == (n,) and c.cov_row.shape == (k * n,)
    assert (c.part >= 0).all() and (c.part < k).all()
    # every node is its partition's destination exactly once
    for p in range(k):
        cols = np.sort(c.col[c.part == p])
        assert cols.tolist() == list(range(int(c.m_cols[p])))
    blocks = np.diff(np.append(c.m_off, c.matrix.size))  # |C_p| x |D_p| each
    assert (blocks > 0).all() and (blocks % c.m_cols == 0).all() and (blocks // c.m_cols <= n).all()
    rows = blocks // c.m_cols
    fwd = c.cov_row >= 0
    assert (c.cov_row[fwd] < np.repeat(rows, n)[fwd]).all()
    if c.ov_row.size:
        assert (c.ov_row >= 0).all()
    assert c.ov_ptr[0] == 0 and c.ov_ptr[-1] == c.ov_row.size == c.ov_d.size
    assert np.all(np.diff(c.ov_ptr) >= 1)
    assert (c.cov_d >= -1e-3).all() and (c.ov_d >= -1e-3).all()
    if min_len <= 1:  # no forking: one cover per source
        assert (c.cov_row >= 0).all() and c.ov_row.size == 0 and mean_cover_size(c) == 1.0
    assert mean_cover_size(c) >= 1.0


def walk_path(hops: CoverHops, s: int, t: int, n: int) -> list[int]:
    """Follow ``next_hop`` from ``s`` to ``t`` in Python, at most ``n`` steps (a loop fails, not hangs)."""
    path = [s]
    while path[-1] != t:
        assert len(path) <= n, f"next_hop does not reach {t} from {s}: {path}"
        path.append(next_hop(hops, t, path[-1]))
    return path


def check_paths(net: Network, c: CoverArrays, ref: np.ndarray, pairs) -> None:
    hops = CoverHops(c, net.indptr, net.indices, net.travel_time_s.astype(np.float64))
    w = edge_min(net)
    n = net.n_nodes
    lmin = np.full((n, n), np.inf)
    np.minimum.at(lmin, (net.edge_sources, net.indices), net.length_m)
    for s, t in pairs:
        s, t = int(s), int(t)
        assert next_hop(hops, t, t) == t
        path = walk_path(hops, s, t, n)
        assert shortest_path(hops, s, t).tolist() == path
        steps = list(itertools.pairwise(path))
        assert all(np.isfinite(w[u, v]) and u != v for u, v in steps), f"not joined by edges: {path}"
        total = sum(w[u, v] for u, v in steps)
        assert total == pytest.approx(ref[s, t], rel=RTOL, abs=ATOL), (s, t, path)
        assert path_length(hops, net.indptr, net.indices, net.length_m, s, t) == pytest.approx(
            sum(lmin[u, v] for u, v in steps))


# ----------------------------------------------------------------------------------- synthetic grids


def tied(net: Network) -> Network:
    """The same grid with times rounded to 10 s: many equal shortest paths."""
    t = np.maximum(10.0, np.round(net.travel_time_s / 10.0) * 10.0)
    return Network(net.name, net.node_ids, net.lat, net.lon, net.indptr, net.indices, net.length_m, t)


@pytest.fixture(scope="module")
def grids():
    g = manhattan_grid(8, 20)
    out = []
    for net in (g, tied(g)):
        src = net.edge_sources.astype(np.int64)
        assert np.unique(src * net.n_nodes + net.indices).size == net.n_edges  # no parallel edges
        ref = compute_matrices(net)[0].T.astype(np.float64)
        np.testing.assert_allclose(ref, floyd_warshall(net), rtol=1e-6)  # the two references agree
        out.append((net, ref))
    return out


@pytest.mark.parametrize("min_len", [1, 2, 3])
@pytest.mark.parametrize("size", [7, 40, 1000])
@pytest.mark.parametrize("which", [0, 1], ids=["unique", "ties"])
def test_every_pair_is_exact_on_grids(grids, which, size, min_len):
    net, ref = grids[which]
    labels = spatial_partition(net, size)
    c = build_cache(net, labels, min_len)
    check_structure(c, net.n_nodes, min_len)
    assert c.m_off.size == len(groups(labels))
    np.testing.assert_allclose(all_pairs(c, net.n_nodes), ref, rtol=RTOL, atol=ATOL)
    if min_len >= 2 and size < net.n_nodes:
        assert (c.cov_row < 0).any(), "no source uses a cover set: the forking is not exercised"


def test_paths_on_grids(grids):
    rng = np.random.default_rng(1)
    for net, ref in grids:
        for min_len in (1, 2, 3):
            c = build_cache(net, spatial_partition(net, 25), min_len)
            pairs = rng.integers(0, net.n_nodes, (150, 2))
            check_paths(net, c, ref, pairs)


def test_mean_cover_size_by_min_len():
    """L >= 2 uses cover sets: more lookups per query than L = 1 (exactly one), and more as L grows."""
    net = tied(manhattan_grid(8, 20))
    labels = spatial_partition(net, 40)
    sizes = [mean_cover_size(build_cache(net, labels, L)) for L in (1, 2, 3, 4)]
    assert sizes[0] == 1.0, sizes
    assert all(a < b for a, b in itertools.pairwise(sizes)), sizes  # 1.0, 1.14, 1.24, 1.39 today


# ------------------------------------------------------------------------- random multigraphs (hypothesis)

weights = st.one_of(st.integers(1, 3).map(float), st.floats(0.5, 100.0, allow_nan=False, allow_infinity=False))


@st.composite
def scenarios(draw, min_n=2, max_n=36, min_len=(1, 4), kinds=("labels", "few", "one", "singletons")):
    n = draw(st.integers(min_n, max_n))
    perm = draw(st.permutations(range(n)))
    edges = [(perm[i], perm[(i + 1) % n], draw(weights), draw(weights)) for i in range(n)]  # strongly connected
    node = st.integers(0, n - 1)
    # ties, parallel edges, self-loops; sparse graphs (long paths) fork the most
    edges += draw(st.lists(st.tuples(node, node, weights, weights), max_size=2 * n))
    dup = draw(st.lists(st.sampled_from(range(len(edges))), max_size=3))
    edges += [(edges[i][0], edges[i][1], draw(weights), draw(weights)) for i in dup]  # explicit parallel edges
    kind = draw(st.sampled_from(kinds))
    if kind == "labels":
        labels = draw(st.lists(st.integers(-5, 40), min_size=n, max_size=n))
    elif kind == "few":  # a few large partitions, scattered (not regions)
        labels = draw(st.lists(st.sampled_from([-1, 3, 1000]), min_size=n, max_size=n))
    elif kind == "one":
        labels = [7] * n
    else:
        labels = list(range(n))
    return n, edges, np.array(labels, dtype=np.int64), draw(st.integers(*min_len))


def check_scenario(sc, direction: str = "destination") -> None:
    n, edges, labels, min_len = sc
    net = make_net(n, edges)
    ref = floyd_warshall(net)
    if direction == "source":
        c = build_source_cache(net, labels, min_len)  # its layout is a destination cache's (checked below)
    else:
        c = build_cache(net, labels, min_len)
        check_structure(c, n, min_len)
    rows = c.inner.cov[:, 0] if direction == "source" else c.cov_row
    event(f"{direction}, L={min_len}, forked sources: {'yes' if (rows < 0).any() else 'no'}")
    note(f"edges={edges} labels={labels.tolist()} L={min_len}")
    np.testing.assert_allclose(all_pairs(c, n), ref, rtol=RTOL, atol=ATOL)
    pairs = list(itertools.product(range(n), range(n)))
    if len(pairs) > 300:
        pairs = [pairs[i] for i in np.random.default_rng(n).choice(len(pairs), 300, replace=False)]
    check_paths(net, c, ref, pairs)


@pytest.mark.slow
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_every_pair_is_exact_on_random_multigraphs(sc):
    check_scenario(sc)


@pytest.mark.slow
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(min_n=12, max_n=48, min_len=(2, 4), kinds=("labels", "few")))
def test_every_pair_is_exact_on_random_multigraphs_that_fork(sc):
    """Larger sparse graphs with L >= 2, where sources use cover sets far more often."""
    check_scenario(sc)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(min_n=2, max_n=40, min_len=(1, 4)))
def test_source_partition_cache_is_exact_on_random_multigraphs(sc):
    """The symmetrical version (partitions of sources): every pair and path, as the main one."""
    check_scenario(sc, "source")


def test_source_partition_oracle_builds_reloads_and_is_exact(tmp_path):
    net = tied(manhattan_grid(6, 15))
    ref = floyd_warshall(net)
    dst = make_oracle(net, "cache", cache=tmp_path, partition_size=20, min_len=2, jobs=1)
    src = make_oracle(net, "cache", cache=tmp_path, partition_size=20, min_len=2, jobs=1, direction="source")
    assert isinstance(src.time_to, SourceCover) and src.key == dst.key + "-src" and not src.cache_hit
    assert json.loads((tmp_path / "cover" / src.key / "cache.json").read_text())["direction"] == "source"
    again = make_oracle(net, "cache", cache=tmp_path, partition_size=20, min_len=2, jobs=1, direction="source")
    assert again.cache_hit and isinstance(again.time_to, SourceCover) and again.n_nodes == net.n_nodes
    n = net.n_nodes
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    np.testing.assert_allclose(again.travel_time(a, b), ref, rtol=RTOL, atol=ATOL)
    for s_, t_ in [(0, n - 1), (n - 1, 0), (5, 37), (12, 12)]:
        p = again.path(s_, t_)
        assert p[0] == s_ and p[-1] == t_
        assert sum(ref[u, v] for u, v in itertools.pairwise(p)) == pytest.approx(ref[s_, t_], rel=RTOL, abs=ATOL)


def test_parallel_edges_keep_the_fastest():
    """Regression: ``reversed_graph`` summed parallel edges (scipy sums duplicate COO entries)."""
    net = make_net(2, [(0, 1, 5.0, 1.0), (0, 1, 3.0, 1.0), (1, 0, 1.0, 1.0)])
    c = build_cache(net, np.zeros(2), 1)
    assert travel_times(c, np.array([0]), np.array([1]))[0] == 3.0


def test_matrix_oracle_keeps_the_fastest_parallel_edge():
    net = make_net(2, [(0, 1, 5.0, 1.0), (0, 1, 3.0, 1.0), (1, 0, 1.0, 1.0)])
    assert compute_matrices(net)[0][1, 0] == 3.0


# --------------------------------------------------------------------------------------- greedy hitting set


def csr_sets(sets: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    ptr = np.concatenate([[0], np.cumsum([len(s) for s in sets])]).astype(np.int64)
    items = np.array([x for s in sets for x in s], dtype=np.int32)
    return ptr, items


def brute_force_min(sets: list[list[int]], n: int) -> int:
    for k in range(n + 1):
        for pick in itertools.combinations(range(n), k):
            chosen = set(pick)
            if all(chosen.intersection(s) for s in sets):
                return k
    raise AssertionError("unreachable: all nodes hit every nonempty set")


def harmonic(m: int) -> float:
    return sum(1.0 / i for i in range(1, m + 1))


def check_greedy(sets: list[list[int]], n: int) -> tuple[int, int]:
    ptr, items = csr_sets(sets)
    chosen = greedy_hitting_set(ptr, items, n)
    assert chosen.shape == (n,) and chosen.dtype == np.bool_
    assert all(chosen[s].any() for s in sets), "a set is not hit"
    size = int(chosen.sum())
    opt = brute_force_min(sets, n)
    freq = max(sum(x in s for s in sets) for x in range(n))
    assert opt <= size <= harmonic(freq) * opt + 1e-9
    return size, opt


@st.composite
def set_systems(draw):
    n = draw(st.integers(1, 8))
    sets = draw(st.lists(st.lists(st.integers(0, n - 1), min_size=1, max_size=n, unique=True), min_size=1,
                         max_size=12))
    return n, sets


@settings(max_examples=300, deadline=None)
@given(set_systems())
def test_greedy_hitting_set_hits_and_is_near_optimal(ns):
    n, sets = ns
    size, opt = check_greedy(sets, n)
    event("optimal" if size == opt else "not optimal")


def test_greedy_hitting_set_optimality_rate():
    """On 2,000 seeded tiny instances: always within the bound; optimal in most (rate asserted >= 85 %)."""
    rng = np.random.default_rng(0)
    optimal = 0
    trials = 2000
    for _ in range(trials):
        n = int(rng.integers(2, 9))
        sets = [sorted(rng.choice(n, int(rng.integers(1, n + 1)), replace=False).tolist())
                for _ in range(int(rng.integers(1, 13)))]
        size, opt = check_greedy(sets, n)
        optimal += size == opt
    rate = optimal / trials
    print(f"greedy hitting set optimal on {optimal}/{trials} = {rate:.1%} of tiny random instances")
    assert rate >= 0.85


def test_greedy_hitting_set_edge_cases():
    assert not greedy_hitting_set(np.zeros(1, np.int64), np.zeros(0, np.int32), 3).any()  # no sets
    # ties go to the lowest node id
    assert greedy_hitting_set(*csr_sets([[2, 1], [1, 2], [0]]), 3).tolist() == [True, True, False]
    # a node repeated inside a set (never made by the builder) counts once per occurrence: the sets are
    # still all hit, only the choice is no longer by the number of sets
    sets = [[0, 0, 1], [1], [2, 2]]
    chosen = greedy_hitting_set(*csr_sets(sets), 3)
    assert all(chosen[s].any() for s in sets)


def root_path_sets(parent: np.ndarray) -> list[list[int]]:
    sets = []
    for u in range(parent.size):
        path = [u]
        while parent[path[-1]] >= 0:
            path.append(int(parent[path[-1]]))
        sets.append(path)
    return sets


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 40).flatmap(lambda n: st.lists(st.integers(-1, n), min_size=n, max_size=n)))
def test_greedy_on_forest_root_paths_picks_the_roots(raw):
    """With L = 1 the sets are the root paths of a forest: the roots are the minimum hitting set (each
    root's own set is itself), so L = 1 takes them without the greedy; the greedy finds them too."""
    n = len(raw)
    parent = np.array([p if p < u else -1 for u, p in enumerate(raw)], dtype=np.int64)  # parent < child
    sets = root_path_sets(parent)
    roots = {s[-1] for s in sets}
    chosen = greedy_hitting_set(*csr_sets(sets), n)
    assert set(np.flatnonzero(chosen).tolist()) == roots


def test_l1_cover_is_the_forest_roots(grids):
    net, _ = grids[1]
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s, net.n_nodes)
    for dest in groups(spatial_partition(net, 30))[:4]:
        _, hop = destination_trees(rev, dest)
        is_dest = np.zeros(net.n_nodes, np.bool_)
        is_dest[dest] = True
        parent, root, _ = forest(hop, is_dest)
        part = build_partition(rev, dest, 1)
        assert part["cover"].tolist() == np.unique(root).tolist()
        assert set(np.flatnonzero(greedy_hitting_set(*csr_sets(root_path_sets(parent)), net.n_nodes))) == set(
            np.unique(root).tolist())
        assert set(dest.tolist()) <= set(part["cover"].tolist())  # a destination is its own root


# ------------------------------------------------------------------------------------ the oracle, on disk


def oracle_folder(cache: Path, net: Network, size: int, min_len: int) -> Path:
    return cache / "cover" / f"{network_key(net)}-s{size}-L{min_len}"


def test_cover_oracle_builds_saves_and_reloads_memory_mapped(tmp_path):
    net = manhattan_grid(6, 15)
    ref = compute_matrices(net)[0].T
    first = make_oracle(net, "cache", cache=tmp_path, partition_size=20, min_len=2, jobs=1)
    assert isinstance(first, CoverOracle) and not first.cache_hit
    folder = oracle_folder(tmp_path, net, 20, 2)
    meta = json.loads((folder / "cache.json").read_text())
    assert meta["format"] == "cover-v1" and meta["min_len"] == 2 and meta["partition_size"] == 20
    assert meta["partitions"] == first.storage.m_off.size and meta["bytes"] == first.nbytes == nbytes(first.storage)
    for name in ("part", "col", "cov_row", "cov_d", "m_off", "m_cols", "matrix", "ov_ptr", "ov_row", "ov_d"):
        assert (folder / f"{name}.npy").exists()
    assert (folder / "manifest.json").exists()  # the disk cache's completion marker, written last
    assert not (folder / "parts").exists() and not folder.with_name(folder.name + ".work").exists()
    second = make_oracle(net, "cache", cache=tmp_path, partition_size=20, min_len=2, jobs=1)
    assert second.cache_hit and second.key == first.key
    # the stored arrays are memory-mapped; the kernels read a compact copy of the per-source covers
    assert all(isinstance(a, np.memmap) for a in second.storage if isinstance(a, np.ndarray))
    assert isinstance(second.time_to.matrix, np.memmap)
    n = net.n_nodes
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    got1, got2 = first.travel_time(a, b), second.travel_time(a, b)
    assert np.array_equal(got1, got2)
    np.testing.assert_allclose(got2, ref, rtol=RTOL, atol=ATOL)
    for s, t in [(0, n - 1), (n - 1, 0), (5, 37), (12, 12)]:
        assert np.array_equal(first.path(s, t), second.path(s, t))
    # another L is another cache entry
    other = make_oracle(net, "cache", cache=tmp_path, partition_size=20, min_len=1, jobs=1)
    assert not other.cache_hit and other.key != first.key


def test_cover_oracle_on_an_unwritable_cache_location(tmp_path):
    """A cache location that cannot be written: built in a private temporary folder, nothing stored."""
    net = manhattan_grid(4, 6)
    blocker = tmp_path / "a-file"
    blocker.write_text("no folder can be made under a file, even by root")
    oracle = make_oracle(net, "cache", cache=blocker / "cache", partition_size=10, jobs=1)
    assert isinstance(oracle, CoverOracle) and not oracle.cache_hit
    np.testing.assert_allclose(all_pairs(oracle.time_to, net.n_nodes), compute_matrices(net)[0].T,
                               rtol=RTOL, atol=ATOL)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_auto_picks_the_matrix_when_it_fits(tmp_path):
    net = manhattan_grid(4, 6)
    assert isinstance(make_oracle(net, "auto", cache=tmp_path), MatrixOracle)
    small = make_oracle(net, "auto", cache=tmp_path, max_memory_gb=matrix_bytes(net.n_nodes) / 2e9,
                        partition_size=10, jobs=1)
    assert isinstance(small, CoverOracle)


def test_interrupted_build_resumes(tmp_path):
    net = manhattan_grid(6, 15)
    size, min_len = 15, 3
    folder = oracle_folder(tmp_path, net, size, min_len)
    parts = folder.with_name(folder.name + ".work")  # the entry's scratch: partition files while building
    parts.mkdir(parents=True)
    # what an interrupted build leaves: two finished partitions and a half-written temporary file
    dests = groups(spatial_partition(net, size))
    assert len(dests) > 3
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s, net.n_nodes)
    for i in (0, 2):
        np.savez(parts / f"{i:05d}.npz", **build_partition(rev, dests[i], min_len))
    (parts / "00001.npz.4242.tmp.npz").write_bytes(b"half a file")
    calls = []
    oracle = make_oracle(net, "cache", cache=tmp_path, partition_size=size, min_len=min_len, jobs=1,
                         progress=lambda done, total: calls.append((done, total)))
    assert calls[0] == (2, len(dests)) and calls[-1] == (len(dests), len(dests))
    assert len(calls) == len(dests) - 1
    assert not oracle.cache_hit and not parts.exists()
    np.testing.assert_allclose(all_pairs(oracle.time_to, net.n_nodes), compute_matrices(net)[0].T,
                               rtol=RTOL, atol=ATOL)


# ------------------------------------------------------------------------------- simulations on the cache


def _run(tmp_path: Path, extra: list[str], name: str, n_requests: int = 1500, fleet: int = 30,
         duration: int = 3600):
    cfg, base = load_config(None, [f"demand.n_requests={n_requests}", f"fleet.size={fleet}",
                                   f"demand.duration_s={duration}", 'network.oracle="cache"',
                                   "network.cache_partition_size=50", "network.cache_jobs=1",
                                   f"network.cache_dir={json.dumps(str(tmp_path / 'cache'))}", *extra])
    metrics, out = run_scenario(cfg, base, tmp_path / name)
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    return metrics, out


@pytest.mark.parametrize("extra", [[], ["constraints.max_walk_m=300"], ['network.cache_direction="source"']],
                         ids=["rp", "rpmp", "rp-source-partitions"])
def test_simulation_on_the_cover_oracle_passes_the_audit(tmp_path, extra):
    metrics, _ = _run(tmp_path, extra, "run")
    assert 0 < metrics["service_rate_pct"] <= 100
    assert (tmp_path / "cache" / "cover").is_dir()


@pytest.mark.slow
def test_ilp_simulation_on_the_cover_oracle_passes_the_audit(tmp_path):
    metrics, _ = _run(tmp_path, ['dispatch.strategy="ilp"'], "ilp", n_requests=300, fleet=10, duration=1800)
    assert 0 < metrics["service_rate_pct"] <= 100


# ---------------------------------------------------------------------------------------- real Manhattan


@pytest.mark.slow
@pytest.mark.realdata
def test_real_manhattan_cover_is_exact_and_smaller(shared_data, tmp_path):
    require(shared_data, "network/manhattan_wallar/points.csv.gz")
    require(shared_data, "trips/engri_2013-09-01_manhattan/2013-09-01_trip_data_manhattan.csv.gz")
    cfg, base = load_config(EXAMPLE, [f"data_dir={json.dumps(str(shared_data))}"])
    net, _, _ = load_inputs(cfg, base)
    oracle = make_oracle(net, "cache", cache=tmp_path, partition_size=100, min_len=2, jobs=2)
    time_to, _ = compute_matrices(net)
    rng = np.random.default_rng(7)
    a, b = rng.integers(0, net.n_nodes, (2, 20_000))
    np.testing.assert_allclose(oracle.travel_time(a, b), time_to[b, a], rtol=RTOL, atol=ATOL)
    full = matrix_bytes(net.n_nodes)
    print(f"Manhattan {net.n_nodes} nodes: cover cache {oracle.nbytes / 1e6:.1f} MB "
          f"(mean {mean_cover_size(oracle.storage):.2f} lookups/query), full matrix {full / 1e6:.1f} MB "
          f"(times only {time_to.nbytes / 1e6:.1f} MB)")
    assert oracle.nbytes < time_to.nbytes < full
    assert math.isfinite(oracle.info["mean_cover_size"])
