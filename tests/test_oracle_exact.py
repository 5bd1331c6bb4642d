"""The two oracles are the same oracle: equal times, equal next hops, and so the same runs.

Edge times are whole quanta (:data:`starsplus.types.TIME_QUANTUM_S`, 2**-10 s), so every path
time is exact in floats and the matrix (one stored sum) and the cover cache (two stored sums,
added) return the same number; both pick the next hop by one rule (the out-neighbour minimising
``edge + dist``, ties to the lowest id). Checked here:

* :func:`~starsplus.types.quantize_times`: whole quanta, at least one, within half a quantum, idempotent;
* on random strongly connected graphs (hypothesis: ties, parallel edges, any partition, ``L`` 1..3)
  and on grids full of ties: every pair's time and next hop are equal on both oracles (``==``,
  not approximately);
* a run on the matrix and the same run on the cover cache write the same files, byte for byte,
  but for the oracle's own settings in ``run.json`` (synthetic city: RP and RPMP; real Manhattan,
  skipped without the data).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import require
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from starsplus.config import load_config
from starsplus.inputs.netbuild import build_network
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.oracle.cover.build import build_partition, reversed_graph
from starsplus.oracle.cover.cache import CoverHops, assemble, kernel_view
from starsplus.oracle.cover.partition import groups
from starsplus.oracle.matrix import compute_matrices
from starsplus.oracle.query import next_hop, travel_times
from starsplus.rundir.digest import ORACLE_SETTINGS, run_digests
from starsplus.run.scenario import run_scenario
from starsplus.types import TIME_QUANTUM_S, Network, quantize_times

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaIRAssumptionWarning")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 5000.0, allow_nan=False), min_size=1, max_size=50))
def test_quantized_times_are_whole_quanta(times):
    t = np.array(times)
    q = quantize_times(t)
    k = q / TIME_QUANTUM_S
    assert np.array_equal(k, np.rint(k)) and (k >= 1).all()
    assert ((np.abs(q - t) <= TIME_QUANTUM_S / 2 + 1e-12) | (t < TIME_QUANTUM_S)).all()
    assert np.array_equal(quantize_times(q), q)


def cover_of(net: Network, labels: np.ndarray, min_len: int) -> CoverHops:
    rev = reversed_graph(net.indptr, net.indices, net.travel_time_s, net.n_nodes)
    c = assemble([build_partition(rev, dest, min_len) for dest in groups(labels)], net.n_nodes)
    return CoverHops(kernel_view(c), net.indptr, net.indices, net.travel_time_s.astype(np.float64))


def assert_same_oracle(net: Network, hops: CoverHops) -> None:
    n = net.n_nodes
    time_to, next_hop_to = compute_matrices(net)
    a, b = (x.ravel() for x in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    got = travel_times(hops.cache, a, b)
    assert np.array_equal(got, time_to[b, a].astype(np.float64)), "travel times differ"
    for t in range(n):
        for s in range(n):
            assert next_hop(hops, t, s) == next_hop_to[t, s], f"next hop {s} -> {t}"


@st.composite
def graphs(draw):
    n = draw(st.integers(2, 30))
    perm = draw(st.permutations(range(n)))
    w = st.one_of(st.integers(1, 4).map(float), st.floats(0.0, 60.0, allow_nan=False))  # ties and not
    edges = [(perm[i], perm[(i + 1) % n], draw(w)) for i in range(n)]  # a cycle: strongly connected
    edges += draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), w), max_size=2 * n))
    src, dst, tt = (np.array(c) for c in zip(*edges, strict=True))
    rng = np.random.default_rng(n)
    net = build_network("hyp", np.arange(n), 40.75 + 1e-2 * rng.random(n), -73.99 + 1e-2 * rng.random(n),
                        src, dst, 10.0 * tt, tt, weights="network", min_edge_time_s=0.0)
    labels = np.array(draw(st.lists(st.integers(0, 5), min_size=net.n_nodes, max_size=net.n_nodes)))
    return net, labels, draw(st.integers(1, 3))


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graphs())
def test_both_oracles_agree_exactly_on_random_graphs(g):
    net, labels, min_len = g
    assert_same_oracle(net, cover_of(net, labels, min_len))


@pytest.mark.parametrize("tie_s", [None, 10.0], ids=["grid", "grid-with-ties"])
def test_both_oracles_agree_exactly_on_grids(tie_s):
    net = manhattan_grid(6, 12)
    if tie_s:
        net.travel_time_s = quantize_times(np.maximum(tie_s, np.round(net.travel_time_s / tie_s) * tie_s))
    labels = np.arange(net.n_nodes) // 17
    assert_same_oracle(net, cover_of(net, labels, 2))


def same_runs(tmp_path: Path, scenario: str | None, overrides: list[str]) -> dict[str, str]:
    """Run the scenario on each oracle; assert the files are the same; return the digests."""
    digests = []
    for oracle in ("matrix", "cache"):
        cfg, base = load_config(scenario, [*overrides, f'network.oracle="{oracle}"', "network.cache_jobs=1",
                                           f"network.cache_dir={json.dumps(str(tmp_path / 'oracles'))}"])
        _, out = run_scenario(cfg, base, tmp_path / f"run-{oracle}")
        digests.append(run_digests(out, ORACLE_SETTINGS))
    assert digests[0] == digests[1], {k: (v, digests[1].get(k)) for k, v in digests[0].items() if digests[1].get(k) != v}
    raw = [run_digests(tmp_path / f"run-{o}") for o in ("matrix", "cache")]
    assert [k for k in raw[0] if raw[0][k] != raw[1][k]] == ["run.json"]  # it names the oracle, nothing else
    return digests[0]


@pytest.mark.parametrize("extra", [[], ["constraints.max_walk_m=300"]], ids=["rp", "rpmp"])
def test_runs_are_the_same_on_either_oracle(tmp_path, extra):
    same_runs(tmp_path, None, ["demand.n_requests=2000", "fleet.size=40", "demand.duration_s=3600",
                               "network.cache_partition_size=60", *extra])


@pytest.mark.slow
@pytest.mark.realdata
def test_real_sunday_is_the_same_on_either_oracle(shared_data, tmp_path):
    require(shared_data, "network/manhattan_wallar/points.csv.gz")
    require(shared_data, "trips/engri_2013-09-01_manhattan/2013-09-01_trip_data_manhattan.csv.gz")
    same_runs(tmp_path, "manhattan_sunday", [f"data_dir={json.dumps(str(shared_data))}", 'demand.end="00:20"',
                                             "constraints.max_walk_m=200"])
