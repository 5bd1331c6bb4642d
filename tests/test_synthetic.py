"""Tests of the synthetic Manhattan-like city and its gravity-model demand."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from starsplus.errors import StarsError
from starsplus.geo import haversine_m, mph_to_mps, project_local
from starsplus.inputs.synthetic import (
    default_scenario,
    gravity_demand,
    gravity_zones,
    manhattan_grid,
)
from starsplus.types import quantize_times


@pytest.fixture(scope="module")
def scenario():
    return default_scenario(seed=0)


def _edge_set(net) -> set[tuple[int, int]]:
    return set(zip(net.edge_sources.tolist(), net.indices.tolist()))


def test_counts_and_dtypes(scenario):
    net, req = scenario
    assert net.n_nodes == 480 and net.n_edges == 1119
    assert net.name == "synthetic-grid"
    assert net.indptr.dtype == np.int64 and net.indices.dtype == np.int32
    assert net.length_m.dtype == np.float64 and net.travel_time_s.dtype == np.float64
    assert np.array_equal(net.node_ids, np.arange(480))
    assert net.info["n_avenues"] == 12 and net.info["n_streets"] == 40
    assert len(req) == 20000
    assert req.request_id.dtype == np.int64 and np.array_equal(req.request_id, np.arange(20000))
    assert req.origin.dtype == np.int32 and req.destination.dtype == np.int32
    assert req.passengers.dtype == np.int32 and np.all(req.passengers == 1)
    assert req.cleaning == {"input_rows": 20000, "kept": 20000}
    assert req.source_files == ("synthetic",)


def test_csr_well_formed(scenario):
    net, _ = scenario
    assert net.indptr[0] == 0 and net.indptr[-1] == net.n_edges
    assert np.all(np.diff(net.indptr) >= 0)
    src = net.edge_sources
    assert np.all((net.indices >= 0) & (net.indices < net.n_nodes))
    assert np.all(src != net.indices), "self loop"
    key = src.astype(np.int64) * net.n_nodes + net.indices
    assert np.all(np.diff(key) > 0), "edges not strictly sorted by (source, target) or duplicated"


def test_strongly_connected():
    for na, ns in ((12, 40), (5, 7), (2, 2), (9, 23), (3, 11)):
        net = manhattan_grid(n_avenues=na, n_streets=ns)
        adj = csr_matrix((np.ones(net.n_edges), net.indices, net.indptr), shape=(net.n_nodes,) * 2)
        assert connected_components(adj, directed=True, connection="strong")[0] == 1, (na, ns)


def test_one_way_pattern(scenario):
    net, _ = scenario
    na, ns = 12, 40
    edges = _edge_set(net)

    def node(a, s):
        return s * na + a

    for s in range(ns):
        two = s % 10 == 0 or s == ns - 1
        for a in range(na - 1):
            east, west = (node(a, s), node(a + 1, s)) in edges, (node(a + 1, s), node(a, s)) in edges
            assert (east, west) == ((True, True) if two else ((True, False) if s % 2 == 0 else (False, True)))
    for a in range(na):
        two = a % 4 == 0 or a == na - 1
        for s in range(ns - 1):
            north, south = (node(a, s), node(a, s + 1)) in edges, (node(a, s + 1), node(a, s)) in edges
            assert (north, south) == ((True, True) if two else ((True, False) if a % 2 == 0 else (False, True)))
    assert (node(1, 1), node(0, 1)) in edges and (node(0, 1), node(1, 1)) not in edges  # odd street: westbound


def test_geometry_lengths_and_times(scenario):
    net, _ = scenario
    src = net.edge_sources
    straight = haversine_m(net.lat[src], net.lon[src], net.lat[net.indices], net.lon[net.indices])
    ratio = net.length_m / straight
    assert np.all(ratio >= 1.0) and np.all(ratio <= 1.05)
    assert np.array_equal(net.travel_time_s, quantize_times(net.length_m / mph_to_mps(17.5)))  # whole quanta
    assert set(np.round(straight, 0)) == {80.0, 250.0}
    # two-way blocks have the same length both ways; lengths are otherwise (almost surely) distinct
    lengths = dict(zip(zip(src.tolist(), net.indices.tolist()), net.length_m.tolist()))
    assert all(lengths[(v, u)] == w for (u, v), w in lengths.items() if (v, u) in lengths)
    # "north" (along avenues) points 29 degrees east of true north
    x, y = project_local(net.lat, net.lon, 40.75, -73.99)
    bearing = np.degrees(np.arctan2(x[12] - x[0], y[12] - y[0]))
    assert bearing == pytest.approx(29.0, abs=0.1)
    assert np.mean(net.lat) == pytest.approx(40.75, abs=1e-6) and np.mean(net.lon) == pytest.approx(-73.99, abs=1e-6)


def test_grid_determinism():
    a, b, c = manhattan_grid(seed=3), manhattan_grid(seed=3), manhattan_grid(seed=4)
    for f in ("lat", "lon", "indptr", "indices", "length_m", "travel_time_s"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    assert np.array_equal(a.indices, c.indices) and not np.array_equal(a.length_m, c.length_m)


def test_demand_determinism(scenario):
    net, req = scenario
    again = gravity_demand(net, seed=0)
    other = gravity_demand(net, seed=1)
    for f in ("request_time_s", "origin", "destination", "passengers"):
        assert np.array_equal(getattr(req, f), getattr(again, f))
    assert not np.array_equal(req.origin, other.origin)
    assert not np.array_equal(req.request_time_s, other.request_time_s)


def test_times_sorted_in_window(scenario):
    _, req = scenario
    t = req.request_time_s
    assert np.all(np.diff(t) >= 0) and t[0] >= 0 and t[-1] < 4 * 3600.0
    hist = np.histogram(t, bins=8, range=(0, 4 * 3600.0))[0]
    assert hist[3] > 1.3 * hist[0]  # peak mid-window
    short = gravity_demand(manhattan_grid(), n_requests=500, duration_s=600.0, seed=2)
    assert np.all(np.diff(short.request_time_s) >= 0) and short.request_time_s.max() < 600.0
    peaked = gravity_demand(manhattan_grid(), n_requests=4000, duration_s=7200.0, seed=2, peak_hour_s=600.0)
    assert np.median(peaked.request_time_s) < 3600.0


def test_trip_lengths(scenario):
    net, req = scenario
    assert np.all(req.origin != req.destination)
    d = haversine_m(net.lat[req.origin], net.lon[req.origin], net.lat[req.destination], net.lon[req.destination])
    assert np.all(d >= 400.0)
    long = gravity_demand(net, n_requests=2000, seed=5, min_trip_m=1500.0)
    d = haversine_m(net.lat[long.origin], net.lon[long.origin], net.lat[long.destination], net.lon[long.destination])
    assert np.all(d >= 1500.0)


def test_gravity_effect(scenario):
    net, req = scenario
    zone, mass, cen = gravity_zones(net, 24, seed=0)
    assert mass.size == 24 and cen.shape == (24, 2) and np.all(np.bincount(zone) > 0)
    per_node = mass / np.bincount(zone)
    trips = np.bincount(zone[req.origin], minlength=24) + np.bincount(zone[req.destination], minlength=24)
    # rank correlation of zone mass and trips generated
    r = np.corrcoef(np.argsort(np.argsort(mass)), np.argsort(np.argsort(trips)))[0, 1]
    assert r > 0.7
    heavy, light = np.argsort(mass)[-3:], np.argsort(mass)[:3]
    assert trips[heavy].sum() > 2 * trips[light].sum()
    assert per_node.max() > per_node.min()
    # distance decay: a stronger beta makes trips shorter
    far = gravity_demand(net, n_requests=5000, seed=1, beta_per_km=0.0)
    near = gravity_demand(net, n_requests=5000, seed=1, beta_per_km=2.0)

    def mean_len(r):
        return haversine_m(net.lat[r.origin], net.lon[r.origin], net.lat[r.destination], net.lon[r.destination]).mean()

    assert mean_len(near) < 0.85 * mean_len(far)


def test_passengers_file(scenario):
    net, _ = scenario
    req = gravity_demand(net, n_requests=10000, seed=0, passengers="file")
    assert set(np.unique(req.passengers)) <= {1, 2, 3, 4}
    share1 = np.mean(req.passengers == 1)
    assert 0.65 < share1 < 0.8 and np.any(req.passengers == 4)


def test_errors(scenario):
    net, _ = scenario
    with pytest.raises(StarsError):
        manhattan_grid(n_avenues=1)
    with pytest.raises(StarsError):
        gravity_demand(net, passengers="many")
    with pytest.raises(StarsError):
        gravity_demand(net, n_zones=0)
    with pytest.raises(StarsError):
        gravity_demand(net, n_requests=10, min_trip_m=1e6)
    assert len(gravity_demand(net, n_requests=0)) == 0
