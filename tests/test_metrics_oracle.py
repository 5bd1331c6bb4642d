"""Unit tests of the metrics (from hand-made tables) and of the matrix oracle."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from starsplus.errors import StarsError
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.oracle.matrix import (
    build_oracle,
    check_fits,
    compute_matrices,
    matrix_bytes,
)
from starsplus.oracle.query import path_length, shortest_path
from starsplus.rundir.metrics import compute_metrics


def _requests() -> pd.DataFrame:
    return pd.DataFrame({
        "status": ["served", "served", "rejected", "served"],
        "reject_reason": [None, None, "no_feasible_insertion", None],
        "wait_s": [60.0, 120.0, np.nan, 180.0],
        "extra_s": [0.0, 30.0, np.nan, 60.0],
        "total_delay_s": [60.0, 150.0, np.nan, 240.0],
        "walk_pickup_m": [0.0, 100.0, np.nan, 200.0],
        "walk_dropoff_m": [0.0, 50.0, np.nan, 0.0],
        "request_time": [0.0, 600.0, 3000.0, 7200.0],  # a request at exactly 2:00 opens no third hour
        "pickup_time": [60.0, 720.0, np.nan, 7380.0],
        "dropoff_time": [660.0, 1920.0, np.nan, 9180.0],  # 600, 1200 and 1800 s on board
        "passengers": [1, 2, 1, 1],
    })


def _vehicles() -> pd.DataFrame:
    return pd.DataFrame({"distance_m": [1609.344 * 10, 1609.344 * 30], "distance_occupied_m": [1609.344 * 5, 0.0],
                         "distance_empty_m": [1609.344 * 5, 1609.344 * 30], "distance_rebalance_m": [0.0, 1609.344],
                         "passenger_distance_m": [1609.344 * 10, 0.0], "hold_s": [10.0, 30.0]})


def test_metrics_definitions():
    m = compute_metrics(_requests(), _vehicles(), None, horizon_s=2 * 3600.0, speed_mps=10.0)
    assert m["n_requests"] == 4 and m["n_served"] == 3
    assert m["service_rate_pct"] == pytest.approx(75.0)
    assert m["t_wait_s"] == pytest.approx(120.0)
    assert m["t_wait_s_p50"] == pytest.approx(120.0)
    assert m["t_extra_s"] == pytest.approx(30.0)
    assert m["t_total_s"] == pytest.approx(150.0)
    assert m["w_pick_m"] == pytest.approx(100.0) and m["w_drop_m"] == pytest.approx(50 / 3)
    assert m["w_total_m"] == pytest.approx((0 + 150 + 200) / 3)
    assert m["vmt_mi"] == pytest.approx(20.0)  # 40 miles over 2 vehicles
    # the paper's occupancy: rider-seconds on board over fleet x day (2 vehicles x 2 h)
    assert m["day_h"] == 2.0
    assert m["occ"] == pytest.approx((600 * 1 + 1200 * 2 + 1800 * 1) / (2 * 2 * 3600.0))
    assert m["occ_pmi"] == pytest.approx(2.0)  # 10 passenger-miles over 5 occupied miles
    assert m["occ_all"] == pytest.approx(0.25)
    assert m["bph"] == pytest.approx(3 / 2 / 2)  # 3 boardings, 2 vehicles, 2 hours
    m3 = compute_metrics(_requests(), _vehicles(), None, horizon_s=3 * 3600.0, speed_mps=10.0)
    assert m3["bph"] == pytest.approx(3 / 2 / 2) and m3["bph_horizon"] == pytest.approx(3 / 2 / 3)
    assert m["d_hold_s"] == pytest.approx(20.0)
    assert m["d_hold_mi"] == pytest.approx(20.0 * 10.0 / 1609.344)
    assert m["rejected_by_reason"] == {"no_feasible_insertion": 1}


def test_matrix_oracle_matches_dijkstra_and_paths(tmp_path):
    net = manhattan_grid(n_avenues=5, n_streets=7, seed=3)
    time_to, next_hop_to = compute_matrices(net, chunk=7)
    g = csr_matrix((net.travel_time_s, net.indices, net.indptr), shape=(net.n_nodes, net.n_nodes))
    ref = dijkstra(g, directed=True)
    np.testing.assert_allclose(time_to.T, ref, rtol=1e-6, atol=1e-4)  # time_to[t, s] = time s -> t
    # the grid's times are length / speed with unique shortest paths, so the fastest path is the
    # shortest one: its length is the Dijkstra distance over edge lengths, computed independently
    ref_m = dijkstra(csr_matrix((net.length_m, net.indices, net.indptr), shape=g.shape), directed=True)
    rng = np.random.default_rng(0)
    for s, t in rng.integers(0, net.n_nodes, size=(50, 2)):
        path = shortest_path(next_hop_to, s, t)
        assert path[0] == s and path[-1] == t
        legs = [net.travel_time_s[net.indptr[a] + np.flatnonzero(net.indices[net.indptr[a]:net.indptr[a + 1]] == b)[0]]
                for a, b in zip(path[:-1], path[1:])]
        assert sum(legs) == pytest.approx(ref[s, t], abs=1e-6)
        assert path_length(next_hop_to, net.indptr, net.indices, net.length_m, s, t) == pytest.approx(ref_m[s, t])
    first = build_oracle(net, cache=tmp_path)
    again = build_oracle(net, cache=tmp_path)
    assert not first.cache_hit and again.cache_hit
    np.testing.assert_array_equal(first.time_to, again.time_to)


def test_oracle_refuses_before_allocating_when_too_big():
    n = 264_346  # the DIMACS NY graph
    assert matrix_bytes(n) > 300e9
    with pytest.raises(StarsError, match="264,346 nodes"):
        check_fits(n)
    with pytest.raises(StarsError, match="may be used"):
        check_fits(10_000, max_memory_gb=0.1)
    check_fits(4_091)  # Manhattan fits
