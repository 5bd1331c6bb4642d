"""The ILP dispatcher end to end: audited runs in RP and RPMP, several requests per vehicle per batch."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from starsplus.audit.runner import audit_run
from starsplus.config import load_config
from starsplus.run.scenario import run_scenario

SMALL = ["demand.n_requests=1200", "fleet.size=30", "demand.duration_s=3600", 'dispatch.strategy="ilp"']


@pytest.mark.slow
@pytest.mark.parametrize(("walk", "search"), [(0, "auto"), (300, "auto"), (300, "full")])
def test_ilp_runs_are_valid(tmp_path, walk, search):
    cfg, base = load_config(None, [*SMALL, f"constraints.max_walk_m={walk}", 'rebalance.strategy="lp"',
                                   f'ilp.trip_search="{search}"'])
    metrics, out = run_scenario(cfg, base, tmp_path / "run")
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    req = pd.read_parquet(out / "requests.parquet")
    assert len(req) == metrics["n_requests"] and metrics["n_served"] > 0
    assert set(req["reject_reason"].dropna()) <= {"no_vehicle_in_range", "no_feasible_insertion", "not_matched"}
    batches = pd.read_parquet(out / "batches.parquet")
    assert (batches["apply_failed"] == 0).all()  # every chosen route was replayed on the vehicle
    assert batches["assigned"].sum() == metrics["n_served"]
    assert set(batches["ilp_status"]) <= {"optimal", "node_limit", "greedy"}  # no clock: no "time_limit"
    served = req[req["status"] == "served"]
    batch = np.floor((served["request_time"] + cfg.constraints.compute_delay_s) / cfg.rebalance.interval_s)
    # unlike the one-to-one batch dispatchers, a vehicle may take several requests of one batch
    assert served.groupby([served["vehicle_id"], batch]).size().max() > 1
    timings = json.loads((out / "run.json").read_text())["timings_s"]
    assert {"rv_s", "rr_s", "rtv_s", "ilp_s"} <= set(timings["ilp_step_mean_s"])
    if walk:
        assert (served["walk_pickup_m"] > 0).any()


@pytest.mark.slow
@pytest.mark.parametrize("walk", [0, 300])
def test_ilp_delay_cost_runs_are_valid(tmp_path, walk):
    """``ilp.cost = "delay"`` (Alonso-Mora et al.'s cost, not the paper's): audited, every chosen
    route replayed, and a different assignment from the route cost's."""
    over = [*SMALL, f"constraints.max_walk_m={walk}", 'rebalance.strategy="lp"']
    m_d, out = run_scenario(*load_config(None, [*over, 'ilp.cost="delay"']), tmp_path / "delay")
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    assert (pd.read_parquet(out / "batches.parquet")["apply_failed"] == 0).all()
    m_r, _ = run_scenario(*load_config(None, over), tmp_path / "route")
    assert m_d["n_served"] > 0 and (m_d["t_wait_s"], m_d["vmt_mi"]) != (m_r["t_wait_s"], m_r["vmt_mi"])


@pytest.mark.slow
@pytest.mark.parametrize("walk", [0, 300])
def test_ilp_serves_more_than_one_to_one_matching_in_a_batch(tmp_path, walk):
    """One batch (every decision before t = 30 s), the same state: the ILP's feasible set holds every
    one-to-one matching, so it serves at least as many as USTaRS+ (the most matches), and more
    when vehicles can pool. (Over a day it need not: filling vehicles early can cost later.)"""
    over = ["demand.n_requests=60", "fleet.size=15", "demand.duration_s=24", 'rebalance.strategy="none"',
            f"constraints.max_walk_m={walk}"]
    m_ilp, _ = run_scenario(*load_config(None, [*over, 'dispatch.strategy="ilp"']), tmp_path / "ilp")
    m_u, _ = run_scenario(*load_config(None, [*over, 'dispatch.strategy="ustars+"']), tmp_path / "u")
    assert m_u["n_served"] <= 15
    assert m_ilp["n_served"] > m_u["n_served"]


@pytest.mark.slow
def test_ilp_routes_respect_the_stop_slots(tmp_path):
    """Trips of up to four requests must still fit dispatch.max_stops (a route longer than the
    vehicle's stop slots would overwrite another vehicle's list)."""
    cfg, base = load_config(None, [*SMALL, "dispatch.max_stops=5", "constraints.max_walk_m=200"])
    _, out = run_scenario(cfg, base, tmp_path / "run")
    assert audit_run(out).ok
    stops = pd.read_parquet(out / "stops.parquet")
    assert len(stops) > 0


def test_ilp_rejects_unsupported_extra_delay():
    from starsplus.errors import StarsError

    with pytest.raises(StarsError, match="max_extra_s"):
        load_config(None, [*SMALL, "constraints.max_extra_s=300"])
