"""RTV assignment ILP and greedy warm start (starsplus.dispatch.ilp.assign); the rebalancing LP is
tested in test_rebalance_lp.py."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from starsplus.dispatch.ilp.assign import (
    greedy_assignment,
    solve_assignment,
)

PENALTY = 1e5


@st.composite
def instances(draw, max_req=5, max_veh=3, max_edges=10, max_size=3):
    n_req = draw(st.integers(1, max_req))
    n_veh = draw(st.integers(1, max_veh))
    n_e = draw(st.integers(0, max_edges))
    k = min(max_size, n_req)
    trips = np.full((n_e, k), -1, dtype=np.int64)
    veh = np.zeros(n_e, dtype=np.int64)
    cost = np.zeros(n_e)
    for e in range(n_e):
        t = draw(st.lists(st.integers(0, n_req - 1), min_size=1, max_size=k, unique=True))
        trips[e, : len(t)] = t
        veh[e] = draw(st.integers(0, n_veh - 1))
        cost[e] = draw(st.one_of(st.integers(0, 50).map(float), st.floats(0, 5000, allow_nan=False)))
    return trips, veh, cost, n_req, n_veh


def feasible(chosen, trips, veh, n_req, n_veh):
    reqs = trips[chosen].reshape(-1)
    reqs = reqs[reqs >= 0]
    return len(set(veh[chosen].tolist())) == len(chosen) and len(set(reqs.tolist())) == len(reqs)


def objective(chosen, trips, cost, n_req):
    return float(cost[chosen].sum()) + PENALTY * (n_req - int((trips[chosen] >= 0).sum()))


def brute_force(trips, veh, cost, n_req, n_veh):
    best = PENALTY * n_req
    n_e = len(veh)
    for r in range(1, min(n_e, n_veh) + 1):
        for sub in itertools.combinations(range(n_e), r):
            sub = np.array(sub, dtype=np.int64)
            if feasible(sub, trips, veh, n_req, n_veh):
                best = min(best, objective(sub, trips, cost, n_req))
    return best


def random_instance(seed, n_req=40, n_veh=200, n_e=3000):
    rng = np.random.default_rng(seed)
    size = rng.integers(1, 5, n_e)
    trips = np.full((n_e, 4), -1, dtype=np.int64)
    for e in range(n_e):
        trips[e, : size[e]] = rng.choice(n_req, size[e], replace=False)
    return trips, rng.integers(0, n_veh, n_e), rng.uniform(0, 3000, n_e), n_req, n_veh


@settings(max_examples=80, deadline=None)
@given(instances())
def test_ilp_matches_brute_force_and_beats_greedy(inst):
    trips, veh, cost, n_req, n_veh = inst
    res = solve_assignment(trips, veh, cost, n_req, n_veh, mip_rel_gap=0.0)
    assert res.status == "optimal"
    assert res.n_edges == len(veh) and res.n_requests == n_req
    assert res.chosen.dtype == np.int64 and np.all(np.diff(res.chosen) > 0)
    assert feasible(res.chosen, trips, veh, n_req, n_veh)
    assert res.objective == pytest.approx(objective(res.chosen, trips, cost, n_req), rel=1e-12)
    assert res.objective == pytest.approx(brute_force(trips, veh, cost, n_req, n_veh), rel=1e-6, abs=1e-6)
    greedy = greedy_assignment(trips, veh, cost, n_req, n_veh)
    assert feasible(greedy, trips, veh, n_req, n_veh)
    assert res.objective <= objective(greedy, trips, cost, n_req)


@pytest.mark.slow
def test_greedy_order_and_determinism():
    # the 2-trip goes first although singles are cheaper; then the cheaper single for request 2
    trips = np.array([[0, -1], [1, -1], [0, 1], [2, -1], [2, -1]])
    veh = np.array([0, 1, 2, 0, 1])
    cost = np.array([1.0, 1.0, 50.0, 7.0, 3.0])
    assert greedy_assignment(trips, veh, cost, 3, 3).tolist() == [2, 4]
    # ILP agrees: the two cheap singles use vehicles 0 and 1, leaving request 2 ignored (1e5)
    res = solve_assignment(trips, veh, cost, 3, 3, mip_rel_gap=0.0)
    assert res.chosen.tolist() == [2, 4] and res.objective == pytest.approx(53.0)
    inst = random_instance(1)
    a, b = solve_assignment(*inst), solve_assignment(*inst)
    assert np.array_equal(a.chosen, b.chosen) and a.objective == b.objective
    assert np.array_equal(greedy_assignment(*inst), greedy_assignment(*inst))


@pytest.mark.slow
def test_larger_instance_ilp_not_worse_than_greedy():
    trips, veh, cost, n_req, n_veh = inst = random_instance(2)
    res = solve_assignment(*inst)
    greedy = greedy_assignment(*inst)
    assert res.status == "optimal" and 0.0 <= res.mip_gap <= 1e-4
    assert feasible(res.chosen, trips, veh, n_req, n_veh)
    assert res.objective <= objective(greedy, trips, cost, n_req)


def test_tiny_time_limit_returns_feasible_warm_start():
    trips, veh, cost, n_req, n_veh = inst = random_instance(3)
    g_obj = objective(greedy_assignment(*inst), trips, cost, n_req)
    res = solve_assignment(*inst, time_limit_s=1e-6)
    # HiGHS accepted the greedy start: it stops on the clock with an incumbent, not on our fallback
    assert res.status == "time_limit"
    assert feasible(res.chosen, trips, veh, n_req, n_veh)
    assert res.objective <= g_obj
    cold = solve_assignment(*inst, time_limit_s=1e-6, warm_start=False)
    assert cold.status == "greedy"  # without the start HiGHS has nothing at the limit
    assert feasible(cold.chosen, trips, veh, n_req, n_veh)
    assert cold.objective <= g_obj


@pytest.mark.slow
def test_node_limit_is_a_budget_not_a_clock():
    """At ``node_limit`` HiGHS returns its incumbent, feasible and no worse than greedy, and the same
    instance gives the same answer every time (the node count does not depend on the machine)."""
    trips, veh, cost, n_req, n_veh = inst = random_instance(3)
    g_obj = objective(greedy_assignment(*inst), trips, cost, n_req)
    runs = [solve_assignment(*inst, node_limit=1) for _ in range(3)]
    for res in runs:
        assert res.status in {"node_limit", "optimal"} and res.nodes <= 1
        assert feasible(res.chosen, trips, veh, n_req, n_veh)
        assert res.objective <= g_obj
    assert all(np.array_equal(r.chosen, runs[0].chosen) and r.objective == runs[0].objective for r in runs)
    free = solve_assignment(*inst)
    assert free.status == "optimal" and free.objective <= runs[0].objective


def test_lp_iteration_limit_takes_the_greedy_assignment():
    """A large batch's LP relaxation over its iteration budget: the greedy assignment, by the budget
    alone (the same on any machine); within it, the window's result is feasible and not worse."""
    trips, veh, cost, n_req, n_veh = inst = random_instance(4)
    greedy = greedy_assignment(*inst)
    cut = solve_assignment(*inst, reduced_cost_window=100.0, lp_iteration_limit=1)
    assert cut.status == "lp_limit" and cut.lp_iterations >= 1
    assert np.array_equal(np.sort(cut.chosen), np.sort(greedy))
    full = solve_assignment(*inst, reduced_cost_window=100.0, lp_iteration_limit=10**6)
    assert full.status != "lp_limit" and 1 <= full.lp_iterations < 10**6
    assert feasible(full.chosen, trips, veh, n_req, n_veh)
    assert full.objective <= objective(greedy, trips, cost, n_req)


def test_empty_edge_set():
    res = solve_assignment(np.empty((0, 4), dtype=np.int64), [], [], 3, 5)
    assert res.chosen.size == 0 and res.objective == 3 * PENALTY and res.status == "optimal"
    assert greedy_assignment(np.empty((0, 4), dtype=np.int64), [], [], 3, 5).size == 0
    assert solve_assignment(np.empty((0, 4), dtype=np.int64), [], [], 0, 0).objective == 0.0


def test_invalid_inputs():
    trips, veh, cost = np.array([[0, 1]]), np.array([0]), np.array([10.0])
    with pytest.raises(ValueError, match="ignore_penalty"):
        solve_assignment(trips, veh, cost, 2, 1, ignore_penalty=5.0)
    with pytest.raises(ValueError, match="twice"):
        solve_assignment(np.array([[1, 1]]), veh, cost, 2, 1)
    with pytest.raises(ValueError, match="n_req"):
        solve_assignment(np.array([[0, 2]]), veh, cost, 2, 1)
    with pytest.raises(ValueError, match="n_veh"):
        solve_assignment(trips, np.array([1]), cost, 2, 1)
