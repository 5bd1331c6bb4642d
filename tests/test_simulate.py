"""End-to-end runs of small synthetic scenarios through ``run_scenario``: files, accounting,
constraints, determinism, rebalancers, shifts, pruning exactness and the errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from starsplus.config import load_config, parse_config
from starsplus.errors import StarsError
from starsplus.oracle.matrix import compute_matrices
from starsplus.run.scenario import run_scenario
from starsplus.sim.pipeline import load_inputs

SMALL = ["demand.n_requests=2000", "fleet.size=40", "demand.duration_s=3600"]
LIGHT = ["demand.n_requests=300", "fleet.size=40", "demand.duration_s=1800"]
FILES = ["requests.parquet", "stops.parquet", "vehicles.parquet", "nodes.parquet", "edges.parquet",
         "metrics.json", "run.json"]
EPS = 1e-6


@pytest.fixture(scope="module", autouse=True)
def oracle_cache(tmp_path_factory):
    """Keep the oracle's disk cache out of the home folder."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("STARSPLUS_CACHE", str(tmp_path_factory.mktemp("oracle-cache")))
        yield


def run(tmp: Path, name: str, overrides: list[str]):
    cfg, base = load_config(None, overrides)
    metrics, out = run_scenario(cfg, base, tmp / name)
    return cfg, metrics, out


def default_data() -> dict:
    """The default scenario as a plain mapping (to edit what --set cannot express, like lists)."""
    return load_config(None)[0].model_dump()


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("runs")
    cfg, metrics, out = run(tmp, "small", SMALL)
    return cfg, metrics, out, tmp


def tables(out: Path):
    return (pd.read_parquet(out / "requests.parquet"), pd.read_parquet(out / "stops.parquet"),
            pd.read_parquet(out / "vehicles.parquet"))


def test_run_writes_every_file(small):
    _, metrics, out, _ = small
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)
    assert json.loads((out / "metrics.json").read_text()) == metrics
    info = json.loads((out / "run.json").read_text())
    assert info["config"]["fleet"]["size"] == 40
    assert info["dispatch_stats"]["served"] == metrics["n_served"]
    assert info["dispatch_stats"]["requests"] == 2000
    nodes = pd.read_parquet(out / "nodes.parquet")
    edges = pd.read_parquet(out / "edges.parquet")
    assert len(nodes) == info["network"]["nodes"] and len(edges) == info["network"]["edges"]
    assert set(edges["source"]) <= set(nodes["node_id"]) and (edges["travel_time_s"] > 0).all()


def test_every_request_is_accounted_for(small):
    _, _, out, _ = small
    req, stops, veh = tables(out)
    assert len(req) == 2000 and sorted(req["request_id"]) == list(range(2000))
    assert set(req["status"]) <= {"served", "rejected"}
    served = req[req["status"] == "served"]
    rejected = req[req["status"] == "rejected"]
    assert len(served) > 0
    assert served[["pickup_time", "dropoff_time", "vehicle_id"]].notna().all().all()
    assert served["reject_reason"].isna().all()
    assert rejected["reject_reason"].notna().all() and rejected["vehicle_id"].isna().all()
    assert rejected["pickup_time"].isna().all()
    # each served request: one pickup row and one dropoff row, on its vehicle, at its times
    for kind, col, tcol in (("pickup", "pickup_time", "departure_time"), ("dropoff", "dropoff_time", "arrival_time")):
        rows = stops[stops["kind"] == kind]
        assert rows["request_id"].is_unique
        assert set(rows["request_id"]) == set(served["request_id"])
        m = served.merge(rows, on="request_id", suffixes=("", "_stop"))
        assert (m["vehicle_id"] == m["vehicle_id_stop"]).all()
        assert np.allclose(m[col], m[tcol], rtol=0, atol=1e-9)
    assert stops.loc[stops["kind"].isin(["pickup", "dropoff"]), "request_id"].notna().all()
    assert int(veh["served_requests"].sum()) == len(served)


def test_constraints_hold_for_every_served_request(small):
    cfg, _, out, _ = small
    c = cfg.constraints
    req, _, _ = tables(out)
    s = req[req["status"] == "served"]
    assert (s["wait_s"] <= c.max_wait_s + EPS).all()
    assert (s["wait_s"] >= c.compute_delay_s - EPS).all()  # the decision delay counts in the wait
    assert (s["total_delay_s"] <= c.max_total_delay_s + EPS).all()
    assert (s["extra_s"] >= -1e-3).all()  # never faster than the direct trip
    assert (s["dropoff_time"] > s["pickup_time"]).all()


def test_stop_log_is_a_consistent_timeline(small):
    """Per vehicle: rows in driving order, legs take exactly the shortest travel time, load within capacity."""
    cfg, _, out, _ = small
    _, stops, veh = tables(out)
    net, _, _ = load_inputs(cfg, Path.cwd())
    time_to, _ = compute_matrices(net)
    idx = {int(n): k for k, n in enumerate(net.node_ids)}
    cap = dict(zip(veh["vehicle_id"], veh["capacity"]))
    for v, g in stops.groupby("vehicle_id", sort=True):
        g = g.sort_values("seq")
        assert list(g["seq"]) == list(range(len(g)))
        assert g["kind"].iloc[0] == "start" and (g["kind"].iloc[1:] != "start").all()
        nodes = [idx[int(n)] for n in g["node"]]
        arr, dep = g["arrival_time"].to_numpy(), g["departure_time"].to_numpy()
        assert np.isnan(dep[:-1]).sum() == 0, f"vehicle {v}: a row it left has no departure"
        ok = ~np.isnan(dep)
        assert (dep[ok] >= arr[ok] - 1e-9).all()
        leg = time_to[nodes[1:], nodes[:-1]].astype(np.float64)
        # float32 oracle: a leg to a waypoint is a difference of two float32 times, exact to ~1e-4 s
        assert np.allclose(arr[1:] - dep[:-1], leg, rtol=0, atol=1e-3), f"vehicle {v}: leg times"
        load = np.cumsum(np.where(g["kind"].isin(["pickup", "dropoff"]), g["passengers"], 0))
        assert load.min() >= 0 and load.max() <= cap[v] and load[-1] == 0


def test_metrics_are_sane(small):
    cfg, m, out, _ = small
    _, _, veh = tables(out)
    assert m["n_requests"] == 2000 and m["n_served"] + m["n_rejected"] == 2000
    assert 0 <= m["service_rate_pct"] <= 100
    assert m["service_rate_pct"] == pytest.approx(100 * m["n_served"] / 2000)
    assert sum(m["rejected_by_reason"].values()) == m["n_rejected"]
    assert set(m["rejected_by_reason"]) <= {"no_vehicle_in_range", "no_feasible_insertion", "exceeds_capacity",
                                            "not_matched"}
    assert 0 <= m["t_wait_s"] <= cfg.constraints.max_wait_s
    assert m["t_wait_s_p99"] <= cfg.constraints.max_wait_s + EPS
    assert m["t_total_s"] <= cfg.constraints.max_total_delay_s + EPS
    assert m["t_wait_s_p50"] <= m["t_wait_s_p90"] <= m["t_wait_s_p99"]
    assert m["w_pick_m"] == 0 and m["w_drop_m"] == 0  # RP: no walking
    assert 1.0 <= m["occ_pmi"] <= cfg.fleet.capacity and 0 <= m["occ_all"] <= m["occ_pmi"]
    assert 0 < m["occ"] <= cfg.fleet.capacity
    assert m["vmt_mi"] > 0 and m["vmt_empty_mi"] >= 0
    assert m["bph"] == pytest.approx(m["n_served"] / 40 / 1.0)
    assert m["horizon_h"] == 1.0
    assert (veh["distance_occupied_m"] <= veh["distance_m"] + EPS).all()
    assert (veh["passenger_distance_m"] >= veh["distance_occupied_m"] - EPS).all()


def test_same_config_same_bytes_other_seed_other_stops(small):
    _, _, out, tmp = small
    _, _, again = run(tmp, "again", SMALL)
    for name in ("requests.parquet", "stops.parquet", "vehicles.parquet", "metrics.json"):
        assert (out / name).read_bytes() == (again / name).read_bytes(), name
    _, _, other = run(tmp, "seed1", SMALL + ["seed=1"])
    assert (out / "stops.parquet").read_bytes() != (other / "stops.parquet").read_bytes()
    # the fleet seed alone moves the vehicles' start positions
    _, _, fleet_seed = run(tmp, "fleetseed", SMALL + ["fleet.seed=7"])
    assert (out / "stops.parquet").read_bytes() != (fleet_seed / "stops.parquet").read_bytes()
    assert (out / "requests.parquet").read_bytes() != (fleet_seed / "requests.parquet").read_bytes()


def test_pruning_is_exact(small):
    _, metrics, out, tmp = small
    _, m2, off = run(tmp, "noprune", SMALL + ["dispatch.pruning=false"])
    assert (out / "requests.parquet").read_bytes() == (off / "requests.parquet").read_bytes()
    assert (out / "stops.parquet").read_bytes() == (off / "stops.parquet").read_bytes()
    assert m2 == metrics
    stats_on = json.loads((out / "run.json").read_text())["dispatch_stats"]
    stats_off = json.loads((off / "run.json").read_text())["dispatch_stats"]
    assert stats_off["grid_candidates"] == 2000 * 40  # every vehicle looked at
    assert stats_on["grid_candidates"] < stats_off["grid_candidates"]  # the grid does prune
    # the parked vehicles' bound leaves some out unpriced (starsplus.dispatch.parked), never one that wins
    assert stats_on["insertions_evaluated"] + stats_on["skipped_by_cost_bound"] <= stats_off["within_bound"]
    assert stats_on["insertions_evaluated"] < stats_off["insertions_evaluated"]


@pytest.mark.parametrize("strategy", ["none", "stars", "stars+"])
def test_rebalancers(tmp_path, strategy):
    _, m, out = run(tmp_path, strategy, LIGHT + [f"rebalance.strategy={strategy}"])
    req, stops, veh = tables(out)
    info = json.loads((out / "run.json").read_text())
    n_rebalance = int((stops["kind"] == "rebalance").sum())
    assert len(req) == 300 and 0 < m["n_served"] <= 300
    if strategy == "none":
        assert n_rebalance == 0 and info["rebalancing_trips"] == 0
        assert m["vmt_rebalance_mi"] == 0 and (veh["distance_rebalance_m"] == 0).all()
    elif strategy == "stars":
        assert n_rebalance > 0 and info["rebalancing_trips"] >= n_rebalance
        assert m["vmt_rebalance_mi"] > 0 and (veh["distance_rebalance_m"] >= 0).all()
    else:
        assert info["rebalancing_trips"] >= n_rebalance
    assert stops.loc[stops["kind"] == "rebalance", "request_id"].isna().all()
    assert (stops.loc[stops["kind"] == "rebalance", "passengers"] == 0).all()


def test_shifts_take_vehicles_offline(tmp_path):
    data = default_data()
    data["demand"].update(n_requests=600, duration_s=3600)
    data["fleet"].update(size=40, shifts=[{"vehicles": 10, "start_s": 600, "end_s": 1800}])
    cfg = parse_config(data)
    assert cfg.fleet.shifts[0].vehicles == 10
    _, out = run_scenario(cfg, Path.cwd(), tmp_path / "shifts")
    req, stops, _ = tables(out)
    deact = stops[stops["kind"] == "deactivate"]
    assert len(deact) == 10 and deact["vehicle_id"].is_unique
    assert (deact["arrival_time"] >= 600 - EPS).all()
    crun = cfg.constraints.compute_delay_s
    for _, row in deact.iterrows():
        v = row["vehicle_id"]
        end = row["departure_time"] if not math.isnan(row["departure_time"]) else math.inf
        assert end >= 1800 - EPS
        mine = stops[stops["vehicle_id"] == v]
        # nothing happens while it is offline, and no request decided in the shift went to it
        inside = mine[(mine["arrival_time"] > row["arrival_time"]) & (mine["arrival_time"] < end)]
        assert inside.empty, f"vehicle {v} served stops while offline"
        later = mine[mine["seq"] > row["seq"]]
        assert (later["arrival_time"] >= 1800 - EPS).all()
        got = req[(req["vehicle_id"] == v) & (req["request_time"] + crun >= 600) & (req["request_time"] + crun < 1800)]
        assert got.empty, f"vehicle {v} was assigned requests while offline: {list(got['request_id'])}"
    assert (req["status"] == "served").sum() > 0


def test_overlapping_shifts_keep_vehicles_offline(tmp_path):
    data = default_data()
    data["demand"].update(n_requests=600, duration_s=3600)
    data["fleet"].update(size=20, shifts=[{"vehicles": 20, "start_s": 600, "end_s": 1200},
                                          {"vehicles": 20, "start_s": 900, "end_s": 1500}])
    _, out = run_scenario(parse_config(data), Path.cwd(), tmp_path / "overlap")
    req, _, _ = tables(out)
    decided = req["request_time"] + 5.0
    # every vehicle is offline from 600 s to 1500 s: nothing decided then can be served
    during = req[(decided >= 600) & (decided < 1500)]
    assert (during["status"] == "rejected").all(), during.loc[during["status"] == "served", "request_id"].tolist()


def test_implausible_fleet_is_an_error(tmp_path):
    # 6 x 4 = 24 nodes: at most 50 vehicles per node
    cfg, base = load_config(None, ["network.n_avenues=6", "network.n_streets=4", "fleet.size=1201",
                                   "demand.n_requests=10"])
    with pytest.raises(StarsError, match="fleet.size"):
        run_scenario(cfg, base, tmp_path / "big")
    assert not (tmp_path / "big").exists()  # nothing written
    cfg, base = load_config(None, ["network.n_avenues=6", "network.n_streets=4", "fleet.size=1200",
                                   "demand.n_requests=10"])
    metrics, _ = run_scenario(cfg, base, tmp_path / "ok")
    assert metrics["n_requests"] == 10


def test_synthetic_demand_on_a_small_synthetic_network(tmp_path):
    cfg, base = load_config(None, ["network.n_avenues=4", "network.n_streets=5", "fleet.size=5",
                                   "demand.n_requests=10"])
    metrics, _ = run_scenario(cfg, base, tmp_path / "tiny")
    assert metrics["n_requests"] == 10


def test_empty_demand_window_is_an_error(tmp_path):
    table = tmp_path / "requests.csv"
    table.write_text("request_time_s,origin_node,destination_node\n10,0,100\n20,5,300\n")
    cfg, base = load_config(None, [f"demand.path={json.dumps(str(table))}", "demand.format=table",
                                   "demand.start=1000", "demand.end=2000"])
    with pytest.raises(StarsError, match="no requests in the time window"):
        run_scenario(cfg, base, tmp_path / "empty")
    # the same table with an open window runs
    cfg, base = load_config(None, [f"demand.path={json.dumps(str(table))}", "demand.format=table", "fleet.size=5"])
    metrics, _ = run_scenario(cfg, base, tmp_path / "ok")
    assert metrics["n_requests"] == 2


def test_fleet_starting_where_the_demand_is(tmp_path):
    """``fleet.start = "demand"``: every vehicle starts at some request's origin (seeded, repeatable)."""
    _, m, out = run(tmp_path, "demand-start", LIGHT + ['fleet.start="demand"'])
    req, stops, _ = tables(out)
    start = stops.loc[stops["kind"] == "start"].sort_values("vehicle_id")["node"].to_numpy()
    assert start.size == 40 and set(start) <= set(req["origin_node"])
    _, m2, out2 = run(tmp_path, "demand-start-again", LIGHT + ['fleet.start="demand"'])
    assert (out / "stops.parquet").read_bytes() == (out2 / "stops.parquet").read_bytes()
    _, _, out3 = run(tmp_path, "random-start", LIGHT)
    other = pd.read_parquet(out3 / "stops.parquet")
    assert not np.array_equal(other.loc[other["kind"] == "start"].sort_values("vehicle_id")["node"].to_numpy(), start)
