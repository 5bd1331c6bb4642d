"""Batch dispatchers: the one-to-one matching is optimal, and batch runs are valid."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from starsplus.audit.runner import audit_run
from starsplus.config import load_config
from starsplus.dispatch.batch import MATCHINGS, match
from starsplus.run.scenario import run_scenario


def _brute(req, veh, cost):
    """Best one-to-one choice by enumeration: most matches, then least total cost."""
    best = (0, 0.0, ())
    idx = range(len(req))
    for k in range(len(req), 0, -1):
        for combo in itertools.combinations(idx, k):
            if len({req[c] for c in combo}) < k or len({veh[c] for c in combo}) < k:
                continue
            total = sum(cost[c] for c in combo)
            if k > best[0] or (k == best[0] and total < best[1] - 1e-9):
                best = (k, total, combo)
        if best[0] == k:
            break
    return best


@st.composite
def instances(draw):
    n_r = draw(st.integers(1, 4))
    n_v = draw(st.integers(1, 4))
    cells = [(r, v) for r in range(n_r) for v in range(n_v)]
    chosen = draw(st.lists(st.sampled_from(cells), min_size=1, max_size=len(cells), unique=True))
    cost = draw(st.lists(st.integers(0, 50), min_size=len(chosen), max_size=len(chosen)))
    req = np.array([c[0] for c in chosen])
    veh = np.array([c[1] + 100 for c in chosen])
    return req, veh, np.array(cost, dtype=float)


@settings(max_examples=150, deadline=None)
@given(instances())
def test_matching_is_optimal(inst):
    req, veh, cost = inst
    n_best, total_best, _ = _brute(list(req), list(veh), list(cost))
    for weighted, matching in [(True, "hopcroft-karp"), *((False, m) for m in MATCHINGS)]:
        picked = match(req, veh, cost, weighted, matching)
        assert len(set(req[picked])) == len(picked) == len(set(veh[picked]))  # one-to-one
        assert len(picked) == n_best  # every reading maximises the number of matches
        if weighted or matching == "min-cost":
            assert cost[picked].sum() == pytest.approx(total_best)


def test_nearest_first_takes_each_request_its_cheapest_vehicle_unless_a_match_needs_it():
    # request 0 can take vehicles 7 (cost 1) or 8 (cost 9); request 1 only vehicle 8
    req, veh, cost = np.array([0, 0, 1]), np.array([7, 8, 8]), np.array([1.0, 9.0, 5.0])
    assert match(req, veh, cost, False, "nearest-first").tolist() == [0, 2]
    # request 1 can also take 9: request 0 keeps its cheapest, 7, and 1 its cheapest, 8
    req, veh, cost = np.array([0, 0, 1, 1]), np.array([7, 8, 7, 8]), np.array([1.0, 9.0, 2.0, 3.0])
    assert match(req, veh, cost, False, "nearest-first").tolist() == [0, 3]
    # request 1's only vehicle is 0's cheapest: 0 moves on to its next one (an augmenting path)
    req, veh, cost = np.array([0, 0, 1]), np.array([7, 8, 7]), np.array([1.0, 2.0, 3.0])
    assert match(req, veh, cost, False, "nearest-first").tolist() == [1, 2]


def test_empty_batch():
    assert match(np.zeros(0, int), np.zeros(0, int), np.zeros(0), True).size == 0


@pytest.mark.parametrize("strategy", ["ustars+", "wstars+", "ustars+ nearest-first", "ustars+ min-cost"])
@pytest.mark.parametrize("walk", [0, 300])
def test_batch_runs_are_valid(tmp_path, strategy, walk):
    # without carry-over a request's batch is its decision batch (carry-over has its own test below)
    strategy, _, matching = strategy.partition(" ")
    cfg, base = load_config(None, ["demand.n_requests=1500", "fleet.size=30", "demand.duration_s=3600",
                                   f'dispatch.strategy="{strategy}"', f"constraints.max_walk_m={walk}",
                                   "dispatch.batch_carry_over=false", f'dispatch.matching="{matching or "hopcroft-karp"}"'])
    metrics, out = run_scenario(cfg, base, tmp_path / "run")
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    req = pd.read_parquet(out / "requests.parquet")
    served = req[req["status"] == "served"]
    batch = np.floor((served["request_time"] + cfg.constraints.compute_delay_s) / cfg.rebalance.interval_s)
    per_vehicle_batch = served.groupby([served["vehicle_id"], batch]).size()
    assert per_vehicle_batch.max() == 1  # at most one new request per vehicle per batch
    # decided at the end of the batch: no boarding before then
    assert (served["pickup_time"] >= (batch + 1) * cfg.rebalance.interval_s - 1e-9).all()
    assert metrics["n_served"] > 0
    assert set(req["reject_reason"].dropna()) <= {"no_vehicle_in_range", "no_feasible_insertion", "not_matched"}


@pytest.mark.slow
@pytest.mark.parametrize("walk", [0, 300])
def test_carry_over_retries_unmatched_requests(tmp_path, walk):
    """Carried requests are retried in later batches: valid, and all accounted for.

    (Carrying over does not always serve more: an old request's tight window can take a vehicle
    that two fresh ones would have shared; the real-day effect is in docs/benchmarks.md.)
    """
    over = ["demand.n_requests=1500", "fleet.size=30", "demand.duration_s=3600", 'dispatch.strategy="wstars+"',
            f"constraints.max_walk_m={walk}"]
    cfg, base = load_config(None, [*over, "dispatch.batch_carry_over=true"])
    m_carry, out = run_scenario(cfg, base, tmp_path / "carry")
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    req = pd.read_parquet(out / "requests.parquet")
    assert len(req) == m_carry["n_requests"] and set(req["status"]) <= {"served", "rejected"}
    served = req[req["status"] == "served"]
    own_batch_end = (np.floor((served["request_time"] + cfg.constraints.compute_delay_s) / cfg.rebalance.interval_s)
                     + 1) * cfg.rebalance.interval_s
    # some requests were matched only in a later batch, and none boarded after its pickup window
    assert (served["pickup_time"] > own_batch_end + cfg.rebalance.interval_s).any()
    assert (served["pickup_time"] <= served["request_time"] + cfg.constraints.max_wait_s + 1e-6).all()


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["ustars+", "wstars+"])
def test_a_batch_decided_one_interval_late(tmp_path, strategy):
    # dispatch.batch_decision = "next-interval": a request waits for the end of the interval after its own
    common = ["demand.n_requests=1500", "fleet.size=30", "demand.duration_s=3600", f'dispatch.strategy="{strategy}"',
              "dispatch.batch_carry_over=false"]
    cfg, base = load_config(None, [*common, 'dispatch.batch_decision="next-interval"'])
    metrics, out = run_scenario(cfg, base, tmp_path / "late")
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    req = pd.read_parquet(out / "requests.parquet")
    assert (req["status"] != "pending").all() and len(req) == cfg.demand.n_requests  # the last batch decided too
    served = req[req["status"] == "served"]
    batch = np.floor((served["request_time"] + cfg.constraints.compute_delay_s) / cfg.rebalance.interval_s)
    assert (served["pickup_time"] >= (batch + 2) * cfg.rebalance.interval_s - 1e-9).all()
    assert served.groupby([served["vehicle_id"], batch]).size().max() == 1
    on_time, _ = run_scenario(load_config(None, common)[0], base, tmp_path / "on-time")
    assert metrics["t_wait_s"] > on_time["t_wait_s"]  # half an interval more on average, at least


@pytest.mark.parametrize("walk", [0, 300])
def test_cheapest_candidates_keep_the_least_cost_matching(tmp_path, monkeypatch, walk):
    """``dispatch.batch_candidates = "cheapest"``: each request keeps its pairs up to the batch-size-th
    cheapest, the parked vehicles visited best first. No least-cost matching uses a pair left out:
    up to the first batch whose matching differs, WSTaRS+ and USTaRS+'s min-cost matching have the
    same total cost there (a tie between vehicles, which the solver breaks by the columns it is
    given), the cost-blind Hopcroft-Karp as many matches; fewer vehicles are priced, and every run
    is valid."""
    import starsplus.dispatch.batch as batch

    common = ["demand.n_requests=1500", "fleet.size=300", "demand.duration_s=3600", f"constraints.max_walk_m={walk}"]
    real_match = batch.match
    for strategy, matching in (("wstars+", "hopcroft-karp"), ("ustars+", "min-cost"), ("ustars+", "hopcroft-karp")):
        runs = {}
        for cand in ("all", "cheapest"):
            log: list[tuple] = []

            def logged(req, veh, cost, weighted, how="hopcroft-karp", log=log):
                chosen = real_match(req, veh, cost, weighted, how)
                log.append((float(cost[chosen].sum()), chosen.size, sorted(zip(req[chosen], veh[chosen]))))
                return chosen

            monkeypatch.setattr(batch, "match", logged)
            cfg, base = load_config(None, [*common, f'dispatch.strategy="{strategy}"', f'dispatch.matching="{matching}"',
                                           f'dispatch.batch_candidates="{cand}"'])
            metrics, out = run_scenario(cfg, base, tmp_path / f"{strategy}-{matching}-{cand}")
            report = audit_run(out)
            assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
            info = json.loads((out / "run.json").read_text())
            runs[cand] = (log, info["dispatch_stats"]["insertions_evaluated"])
        (every, priced_all), (cheap, priced_cheap) = runs["all"], runs["cheapest"]
        assert priced_cheap < 0.75 * priced_all, (strategy, matching, priced_cheap, priced_all)
        first = next((k for k, (a, b) in enumerate(zip(every, cheap)) if a[2] != b[2]), None)
        for a, b in zip(every[:first + 1 if first is not None else None], cheap):
            assert a[1] == b[1]  # as many matches
            if strategy == "wstars+" or matching == "min-cost":
                assert a[0] == pytest.approx(b[0], abs=1e-6)  # at the same least total cost


@pytest.mark.parametrize("decision", ["interval-end", "next-interval"])
def test_limits_from_the_batch_decision(tmp_path, decision):
    """``dispatch.batch_limits_from = "decision"``: T_wait and T_total count from the batch's decision
    time, so waits go past T_wait by up to the batch's delay and never past the decision + T_wait;
    run.json says where the limits start and the audit checks them from there (and, told nothing,
    finds the waits over T_wait)."""
    common = ["demand.n_requests=1500", "fleet.size=30", "demand.duration_s=3600", 'dispatch.strategy="wstars+"',
              f'dispatch.batch_decision="{decision}"']
    cfg, base = load_config(None, [*common, 'dispatch.batch_limits_from="decision"'])
    _, out = run_scenario(cfg, base, tmp_path / "decision")
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    info = json.loads((out / "run.json").read_text())
    late = 2.0 if decision == "next-interval" else 1.0
    assert info["resolved"]["limits_from"] == {"interval_s": cfg.rebalance.interval_s,
                                               "compute_delay_s": cfg.constraints.compute_delay_s, "intervals": late}
    req = pd.read_parquet(out / "requests.parquet")
    served = req[req["status"] == "served"]
    dt, c = cfg.rebalance.interval_s, cfg.constraints.compute_delay_s
    start = (np.floor((served["request_time"] + c) / dt) + late) * dt
    wait = served["pickup_time"] - served["request_time"]
    assert (wait > cfg.constraints.max_wait_s + 1e-6).any()  # the reading lets waits past T_wait ...
    assert (served["pickup_time"] - start <= cfg.constraints.max_wait_s + 1e-6).all()  # ... from the decision on
    assert (wait <= cfg.constraints.max_wait_s + late * dt + c + 1e-6).all()
    # the audit, told the limits start at the request time, finds the waits past T_wait
    info["resolved"].pop("limits_from")
    (out / "run.json").write_text(json.dumps(info))
    told_nothing = audit_run(out)
    assert not told_nothing.ok
    assert any("> max_wait_s" in v for ch in told_nothing.checks for v in map(str, ch.violations))
    # and the default leaves run.json without the key
    cfg, base = load_config(None, common)
    _, out = run_scenario(cfg, base, tmp_path / "request")
    assert "limits_from" not in json.loads((out / "run.json").read_text())["resolved"]


def test_route_cost_counts_each_vehicles_whole_plan():
    """``dispatch.batch_cost = "route"``: a pair costs its vehicle's whole plan with the request, so
    of two vehicles adding the same driving time the one with the shorter plan is matched."""
    from test_insertion import LINE, make_network, make_requests

    from starsplus.dispatch.batch import route_durations
    from starsplus.dispatch.greedy import apply_insertion
    from starsplus.model.fleet import new_fleet
    from starsplus.oracle.matrix import compute_matrices

    time_to, _ = compute_matrices(make_network(5, LINE))
    f = new_fleet(np.array([4, 4], np.int32), np.array([0, 0], np.int32), 16, 64)
    rq = make_requests([{"t": 0.0, "o": 1, "d": 3, "p": 1, "wait": 1000, "total": 1000, "hold": 0}], time_to)
    apply_insertion(f, rq, 1, 0, 0, 0, 0.0)  # vehicle 1: pick up at 1 (3 s), drop at 3 (5 + 7 s)
    assert list(route_durations(f, np.array([1, 0, 1]), 0.0, time_to)) == [15.0, 0.0, 15.0]
    assert list(route_durations(f, np.array([0]), 10.0, time_to)) == [0.0]  # an idle vehicle has no plan
    # the same added cost on both vehicles: by itself a tie (vehicle 0 wins by index); with the plans
    # added, the idle vehicle 0 wins whatever the order
    req, veh, added = np.array([0, 0]), np.array([1, 0]), np.array([10.0, 10.0])
    route = added + route_durations(f, veh, 0.0, time_to)
    assert veh[match(req, veh, route, True)].tolist() == [0]


@pytest.mark.parametrize("walk", [0, 300])
def test_route_cost_runs_are_valid_and_differ(tmp_path, walk):
    common = ["demand.n_requests=1500", "fleet.size=30", "demand.duration_s=3600", 'dispatch.strategy="wstars+"',
              f"constraints.max_walk_m={walk}"]
    runs = {}
    for cost in ("vmt", "route"):
        cfg, base = load_config(None, [*common, f'dispatch.batch_cost="{cost}"'])
        runs[cost], out = run_scenario(cfg, base, tmp_path / cost)
        report = audit_run(out)
        assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    assert runs["vmt"]["vmt_mi"] != runs["route"]["vmt_mi"]
