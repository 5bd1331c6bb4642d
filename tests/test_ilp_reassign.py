"""ILP re-assignment between batches (``ilp.reassign``) and the route-duration cost (``ilp.cost``).

* the assignment ILP: a route-duration objective with each vehicle's no-trip cost has the optimum
  of the added-time one; required requests (assigned in earlier batches) are always assigned, by
  the ILP and by its greedy warm start; solved on the edges within a reduced-cost window of the
  LP relaxation, it is never wrong about being optimal;
* a hand-made line: a request assigned to the only vehicle that could take it moves to a vehicle
  that gets free nearer in a later batch (and stays with the first without re-assignment);
* synthetic runs with meeting points: every request assigned once is served, at the pickup and
  dropoff points it was first told, with the ready time it was first told; even when applying a
  re-assignment fails (forced here) the rider stays on her vehicle; with and without the pool of
  unassigned requests (``dispatch.batch_carry_over``); every run passes the audit.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from starsplus.audit.runner import audit_run
from starsplus.config import load_config
from starsplus.dispatch.ilp import dispatcher as ilp_dispatcher
from starsplus.dispatch.ilp.assign import greedy_assignment, solve_assignment
from starsplus.model.layouts import RequestStatus
from starsplus.run.scenario import run_scenario

PENALTY = 1e5


@pytest.fixture(autouse=True)
def oracle_cache(tmp_path, monkeypatch):
    """Keep the oracle's disk cache out of the home folder."""
    monkeypatch.setenv("STARSPLUS_CACHE", str(tmp_path / "oracle-cache"))


# ----------------------------------------------------------------------------------------------
# the assignment ILP

@st.composite
def instances(draw):
    """Random RTV edges; some vehicles hold a fallback edge (their current plan) of required requests."""
    n_req = draw(st.integers(1, 6))
    n_veh = draw(st.integers(1, 4))
    edges: list[tuple[list[int], int, float]] = []
    required = np.full(n_req, -1, np.int64)
    free = list(range(n_req))
    for j in range(n_veh):  # a vehicle's plan: 1-2 of the requests nobody else holds
        if free and draw(st.booleans()):
            k = draw(st.integers(1, min(2, len(free))))
            members, free = free[:k], free[k:]
            required[members] = len(edges)
            edges.append((members, j, float(draw(st.integers(0, 400)))))
    for _ in range(draw(st.integers(0, 8))):
        t = draw(st.lists(st.integers(0, n_req - 1), min_size=1, max_size=min(3, n_req), unique=True))
        edges.append((t, draw(st.integers(0, n_veh - 1)), float(draw(st.integers(0, 400)))))
    trips = np.full((len(edges), 3), -1, np.int64)
    for e, (t, _, _) in enumerate(edges):
        trips[e, : len(t)] = sorted(t)
    veh = np.array([v for _, v, _ in edges], np.int64)
    cost = np.array([c for _, _, c in edges])
    c0 = np.array([float(draw(st.integers(0, 300))) for _ in range(n_veh)])
    return trips, veh, cost, n_req, n_veh, required, c0


def _feasible(chosen, trips, veh, n_req, required):
    members = trips[chosen].reshape(-1)
    members = members[members >= 0]
    return (len(set(veh[chosen].tolist())) == len(chosen) and len(set(members.tolist())) == len(members)
            and set(np.flatnonzero(required >= 0).tolist()) <= set(members.tolist()))


def _brute(trips, veh, cost, n_req, required, c0):
    """Least objective over every feasible edge set (each vehicle without a trip costs ``c0``)."""
    best = np.inf
    for r in range(len(veh) + 1):
        for sub in itertools.combinations(range(len(veh)), r):
            sub = np.array(sub, np.int64)
            if _feasible(sub, trips, veh, n_req, required):
                served = int((trips[sub] >= 0).sum())
                idle = c0.sum() - c0[veh[sub]].sum()
                best = min(best, cost[sub].sum() + idle + PENALTY * (n_req - served))
    return best


@settings(max_examples=60, deadline=None)
@given(instances())
def test_required_requests_are_assigned_and_the_ilp_is_optimal(inst):
    trips, veh, cost, n_req, n_veh, required, c0 = inst
    route = cost + c0[veh]  # a route's whole duration: its added time plus the plan's
    greedy = greedy_assignment(trips, veh, route, n_req, n_veh, vehicle_cost=c0, required_edge=required)
    assert _feasible(greedy, trips, veh, n_req, required)
    res = solve_assignment(trips, veh, route, n_req, n_veh, mip_rel_gap=0.0, vehicle_cost=c0, required_edge=required)
    assert _feasible(res.chosen, trips, veh, n_req, required)
    assert res.objective == pytest.approx(_brute(trips, veh, route, n_req, required, c0), abs=1e-6)
    # the added-time model (no vehicle cost) has the same optimum, less the constant sum of c0
    added = solve_assignment(trips, veh, cost, n_req, n_veh, mip_rel_gap=0.0, required_edge=required)
    assert added.objective == pytest.approx(res.objective - c0.sum(), abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(instances(), st.sampled_from([0.0, 20.0, 1e9]))
def test_the_ilp_on_the_edges_within_a_reduced_cost_window(inst, window):
    """Solved on the edges whose LP reduced cost is within the window: always feasible, never better
    than the optimum, and the optimum whenever it says so (a window above every cost: always)."""
    trips, veh, cost, n_req, n_veh, required, c0 = inst
    route = cost + c0[veh]
    res = solve_assignment(trips, veh, route, n_req, n_veh, mip_rel_gap=0.0, vehicle_cost=c0, required_edge=required,
                           reduced_cost_window=window)
    assert _feasible(res.chosen, trips, veh, n_req, required)
    best = _brute(trips, veh, route, n_req, required, c0)
    assert res.objective >= best - 1e-6
    assert res.status in {"optimal", "restricted", "greedy"}
    if res.status == "optimal" or window == 1e9:
        assert res.objective == pytest.approx(best, abs=1e-6)


def test_greedy_does_not_take_an_edge_that_would_strand_a_required_request():
    # request 0 is vehicle 0's (its plan, edge 0); edge 1 (cheap) gives vehicle 0 request 1 only:
    # taking it would leave request 0 without a vehicle, as no other edge serves it
    trips = np.array([[0, -1], [1, -1], [0, 1]], np.int64)
    veh = np.array([0, 0, 1], np.int64)
    cost = np.array([100.0, 1.0, 500.0])
    required = np.array([0, -1], np.int64)
    greedy = greedy_assignment(trips, veh, cost, 2, 2, required_edge=required)
    assert greedy.tolist() == [2]  # the pair on vehicle 1 (largest first), and vehicle 0 goes free
    res = solve_assignment(trips, veh, cost, 2, 2, mip_rel_gap=0.0, required_edge=required)
    assert res.chosen.tolist() == [2]
    assert greedy_assignment(trips[:2], veh[:2], cost[:2], 2, 2, required_edge=required).tolist() == [0]
    with pytest.raises(ValueError, match="fallback"):  # a fallback edge must hold exactly its requests
        solve_assignment(trips, veh, cost, 2, 2, required_edge=np.array([2, -1], np.int64))


# ----------------------------------------------------------------------------------------------
# a hand-made line: a vehicle that gets free nearer takes the request over

def _line(tmp_path, n=16, edge_s=50.0):
    """Nodes 0..n-1 on a line (about 500 m apart), ``edge_s`` seconds between neighbours."""
    d = tmp_path / "line"
    d.mkdir()
    pd.DataFrame({"node_id": range(n), "lat": 40.70 + 0.0045 * np.arange(n), "lon": -74.0}).to_csv(
        d / "nodes.csv", index=False)
    a = np.arange(n - 1)
    pd.DataFrame({"source": np.r_[a, a + 1], "target": np.r_[a + 1, a], "length_m": 500.0,
                  "travel_time_s": edge_s}).to_csv(d / "edges.csv", index=False)
    return d


def test_a_request_moves_to_a_vehicle_that_gets_free_nearer(tmp_path, monkeypatch):
    """Vehicle 0 idles at node 0, vehicle 1 at node 8 (50 s per edge; dispatch.max_stops = 2, so a
    vehicle with a stop left takes no one). Request 0 (t = 0 s, 8 -> 6) goes to vehicle 1, which
    drops it at 130 s. Request 1 (t = 40 s, 5 -> 4) can go only to vehicle 0 in the batch decided at
    60 s (pickup at 310 s, 270 s after the request); from the batch decided at 150 s vehicle 1 is
    free one node away (pickup at 200 s): with re-assignment request 1 moves to it. Request 2
    (t = 200 s, 15 -> 14, out of everyone's reach) only keeps batches coming until then."""
    net = _line(tmp_path)
    pd.DataFrame({"request_time_s": [0.0, 40.0, 200.0], "origin_node": [8, 5, 15],
                  "destination_node": [6, 4, 14]}).to_csv(tmp_path / "requests.csv", index=False)
    monkeypatch.setattr("starsplus.sim.simulate.initial_positions",
                        lambda n_nodes, size, seed, origins=None: np.array([0, 8], np.int32))
    served_by = {}
    for reassign in (True, False):
        cfg, base = load_config(None, [
            f'network.path="{net}"', 'network.format="csv"', 'network.weights="network"',
            f'demand.path="{tmp_path / "requests.csv"}"', 'demand.format="table"', 'demand.passengers="one"',
            "fleet.size=2", "dispatch.max_stops=2", 'dispatch.strategy="ilp"', 'rebalance.strategy="none"',
            f"ilp.reassign={str(reassign).lower()}"])
        metrics, out = run_scenario(cfg, base, tmp_path / f"run-{reassign}")
        report = audit_run(out)
        assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
        assert metrics["n_served"] == 2
        req = pd.read_parquet(out / "requests.parquet").set_index("request_id")
        served_by[reassign] = req["vehicle_id"].tolist()[:2]
        batches = pd.read_parquet(out / "batches.parquet")
        assert batches["moved"].sum() == (1 if reassign else 0)
        if reassign:
            assert req.loc[1, "pickup_time"] == pytest.approx(200.0)
            stops = pd.read_parquet(out / "stops.parquet")
            left = stops[stops["vehicle_id"] != req.loc[1, "vehicle_id"]]  # the vehicle it left: now idle
            assert "idle" in set(left["kind"]) and not {"pickup", "dropoff"} & set(left["kind"])
    assert served_by[False][0] != served_by[False][1]  # without re-assignment request 1 stays with vehicle 0
    assert served_by[True][0] == served_by[True][1] == served_by[False][0]


# ----------------------------------------------------------------------------------------------
# synthetic runs: a rider told where to walk is never stranded

LIGHT = ["demand.n_requests=400", "fleet.size=15", "demand.duration_s=1200", 'dispatch.strategy="ilp"',
         'rebalance.strategy="lp"']


def _recording(monkeypatch):
    """Record, after each batch, what every request assigned so far was first told, and every
    batch where an assigned request had lost its vehicle or was told something else."""
    told: dict[int, tuple[int, int, float]] = {}
    changed: list[tuple[float, int]] = []
    original = ilp_dispatcher.IlpDispatcher.dispatch_window

    def wrapped(self, sim, lo, hi, t_grid):
        original(self, sim, lo, hi, t_grid)
        rq = sim.rq
        for r in np.flatnonzero(rq.status == RequestStatus.ASSIGNED):
            now = (int(rq.pickup_node[r]), int(rq.dropoff_node[r]), float(rq.ready[r]))
            if told.setdefault(int(r), now) != now:
                changed.append((t_grid, int(r)))
        lost = [r for r in told if rq.status[r] not in (RequestStatus.ASSIGNED, RequestStatus.ONBOARD,
                                                         RequestStatus.DELIVERED)]
        changed.extend((t_grid, r) for r in lost)

    monkeypatch.setattr(ilp_dispatcher.IlpDispatcher, "dispatch_window", wrapped)
    return told, changed


def _failing_apply(monkeypatch):
    """``apply_trips`` that refuses every trip holding a request assigned in an earlier batch."""
    real = ilp_dispatcher.apply_trips

    def apply(f, rq, requests, keys, vehicles, reqs, *rest):
        members = np.stack([(keys >> np.int64(16 * (3 - i))) & 0xFFFF for i in range(4)], axis=1) - 1
        old = np.zeros(keys.size, bool)
        for i in range(4):
            m = members[:, i]
            old |= (m >= 0) & (rq.vehicle[reqs[np.maximum(m, 0)]] >= 0)
        return real(f, rq, requests, keys[~old], vehicles[~old], reqs, *rest) + int(old.sum())

    monkeypatch.setattr(ilp_dispatcher, "apply_trips", apply)


@pytest.mark.slow
@pytest.mark.parametrize(("walk", "fail", "carry"), [(300, False, True), (300, True, True), (0, False, False)])
def test_a_rider_told_where_to_walk_is_never_stranded(tmp_path, monkeypatch, walk, fail, carry):
    told, changed = _recording(monkeypatch)
    if fail:
        _failing_apply(monkeypatch)
    cfg, base = load_config(None, [*LIGHT, f"constraints.max_walk_m={walk}",
                                   f"dispatch.batch_carry_over={str(carry).lower()}"])
    metrics, out = run_scenario(cfg, base, tmp_path / "run")
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    req = pd.read_parquet(out / "requests.parquet")
    nodes = pd.read_parquet(out / "nodes.parquet")["node_id"].to_numpy()  # internal index -> node id
    batches = pd.read_parquet(out / "batches.parquet")
    assert batches["reassignable"].sum() > 0
    if fail:
        assert batches["reassign_fallback"].sum() > 0 and batches["moved"].sum() == 0
    else:
        assert batches["moved"].sum() > 0 and batches["reassign_fallback"].sum() == 0
    assert batches["assigned"].sum() == metrics["n_served"]  # each counted once, when first assigned
    assert told and len(told) == metrics["n_served"] and not changed
    rows = req.set_index("request_id").loc[sorted(told)]
    assert (rows["status"] == "served").all()
    pick = np.array([nodes[told[r][0]] for r in sorted(told)])
    drop = np.array([nodes[told[r][1]] for r in sorted(told)])
    assert (rows["pickup_node"].to_numpy() == pick).all() and (rows["dropoff_node"].to_numpy() == drop).all()
    ready = np.array([told[r][2] for r in sorted(told)])
    assert (rows["pickup_time"].to_numpy() >= ready - 1e-9).all()
