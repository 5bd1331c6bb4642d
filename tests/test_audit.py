"""The audit: passes on a real run, catches each kind of corruption, works without the simulator."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from starsplus.audit.report import (
    ACCOUNTING,
    CAPACITY,
    CHECK_NAMES,
    CONTINUITY,
    DISTANCES,
    FILES,
    METRICS,
    STOPS,
    TIME_WINDOWS,
    WALKING,
)
from starsplus.audit.runner import audit_run
from starsplus.errors import StarsError

# --------------------------------------------------------------------------------------------
# a real run directory from the simulator


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    from starsplus.config import load_config
    from starsplus.run.scenario import run_scenario

    cfg, base = load_config(None, ["demand.n_requests=3000", "fleet.size=60", "demand.duration_s=3600"])
    _, out = run_scenario(cfg, base, tmp_path_factory.mktemp("audit") / "run")
    return out


@pytest.fixture
def copy(run_dir, tmp_path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(run_dir, dst)
    return dst


def _read(d: Path, name: str) -> pd.DataFrame:
    return pd.read_parquet(d / f"{name}.parquet")


def _write(df: pd.DataFrame, d: Path, name: str) -> None:
    df.to_parquet(d / f"{name}.parquet", index=False)


def _failing(report) -> set[str]:
    return {c.name for c in report.checks if not c.ok}


def _served_pooled(stops: pd.DataFrame, req: pd.DataFrame) -> int:
    """A served request whose pickup is not its vehicle's last row."""
    served = req[req["status"] == "served"]
    return int(served["request_id"].iloc[len(served) // 2])


@pytest.mark.slow
def test_real_run_passes(run_dir):
    report = audit_run(run_dir)
    assert [c.name for c in report.checks] == list(CHECK_NAMES)
    assert report.ok, [v for c in report.checks for v in c.violations[:5]]
    assert report.n_violations == 0
    assert "3,000 requests, 60 vehicles" in report.summary
    assert "stops checked" in report.summary


def test_wait_over_limit(copy):
    req = _read(copy, "requests")
    i = int(np.flatnonzero(req["status"] == "served")[0])
    req.loc[i, "pickup_time"] = req.loc[i, "request_time"] + 301.0
    _write(req, copy, "requests")
    report = audit_run(copy)
    msgs = report.check(TIME_WINDOWS).violations
    rid = int(req.loc[i, "request_id"])
    assert any(f"request {rid}" in m and "max_wait_s" in m for m in msgs), msgs
    assert any(f"request {rid}" in m and "pickup row departs" in m for m in report.check(STOPS).violations)


def test_dropped_request_row(copy):
    req = _read(copy, "requests")
    rid = int(req.loc[req["status"] == "served", "request_id"].iloc[10])
    _write(req[req["request_id"] != rid], copy, "requests")
    report = audit_run(copy)
    acc = report.check(ACCOUNTING).violations
    assert any("run.json demand.requests" in m for m in acc), acc
    assert any("metrics.json n_requests" in m for m in acc), acc
    assert any(f"unknown request {rid}" in m for m in report.check(STOPS).violations)


def test_pickup_row_removed(copy):
    stops = _read(copy, "stops")
    req = _read(copy, "requests")
    rid = _served_pooled(stops, req)
    drop = (stops["kind"] == "pickup") & (stops["request_id"] == rid)
    assert drop.sum() == 1
    v = int(stops.loc[drop, "vehicle_id"].iloc[0])
    stops = stops[~drop].copy()
    mine = stops["vehicle_id"] == v
    stops.loc[mine, "seq"] = np.arange(mine.sum(), dtype=np.int32)  # keep seq contiguous: only the pickup is gone
    _write(stops, copy, "stops")
    report = audit_run(copy)
    assert any(f"request {rid}: served but has 0 pickup rows" in m for m in report.check(STOPS).violations)
    assert not report.check(CAPACITY).ok  # the dropoff without its pickup drives occupancy wrong


def test_capacity_overflow(copy):
    stops = _read(copy, "stops")
    veh = _read(copy, "vehicles")
    k = int(np.flatnonzero(stops["kind"] == "pickup")[0])
    cap = int(veh.loc[veh["vehicle_id"] == stops.loc[k, "vehicle_id"], "capacity"].iloc[0])
    stops.loc[k, "passengers"] = cap + 1
    _write(stops, copy, "stops")
    report = audit_run(copy)
    v = int(stops.loc[k, "vehicle_id"])
    msgs = report.check(CAPACITY).violations
    assert any(f"vehicle {v} seq" in m and f"capacity {cap}" in m for m in msgs), msgs
    assert any("pickup row boards" in m for m in report.check(STOPS).violations)


def test_teleport_node(copy):
    stops = _read(copy, "stops")
    nodes = _read(copy, "nodes")["node_id"].to_numpy()
    k = int(np.flatnonzero(stops["kind"] == "waypoint")[0])
    old = int(stops.loc[k, "node"])
    stops.loc[k, "node"] = int(nodes[(np.flatnonzero(nodes == old)[0] + len(nodes) // 2) % len(nodes)])
    _write(stops, copy, "stops")
    report = audit_run(copy)
    v, seq = int(stops.loc[k, "vehicle_id"]), int(stops.loc[k, "seq"])
    msgs = report.check(CONTINUITY).violations
    assert any(f"vehicle {v} seq {seq - 1} -> {seq}:" in m for m in msgs), msgs


def test_teleport_time(copy):
    stops = _read(copy, "stops")
    k = int(np.flatnonzero((stops["kind"] == "waypoint") & (stops["seq"] > 1))[0])
    stops.loc[k, "arrival_time"] -= 20.0  # arrives 20 s sooner than physically possible
    _write(stops, copy, "stops")
    report = audit_run(copy)
    v, seq = int(stops.loc[k, "vehicle_id"]), int(stops.loc[k, "seq"])
    msgs = report.check(CONTINUITY).violations
    assert any(f"vehicle {v} seq {seq - 1} -> {seq}:" in m and "shortest time" in m for m in msgs), msgs


def test_precedence_swap(copy):
    stops = _read(copy, "stops")
    req = _read(copy, "requests")
    rid = _served_pooled(stops, req)
    p = stops.index[(stops["kind"] == "pickup") & (stops["request_id"] == rid)][0]
    q = stops.index[(stops["kind"] == "dropoff") & (stops["request_id"] == rid)][0]
    stops.loc[p, "seq"], stops.loc[q, "seq"] = stops.loc[q, "seq"], stops.loc[p, "seq"]
    _write(stops, copy, "stops")
    report = audit_run(copy)
    msgs = report.check(STOPS).violations
    assert any(f"request {rid}" in m and "is not before dropoff" in m for m in msgs), msgs


def test_distance_tampered(copy):
    veh = _read(copy, "vehicles")
    veh.loc[3, "distance_m"] *= 1.02
    _write(veh, copy, "vehicles")
    report = audit_run(copy)
    msgs = report.check(DISTANCES).violations
    v = int(veh.loc[3, "vehicle_id"])
    assert any(m.startswith(f"vehicle {v}: distance_m") for m in msgs), msgs
    assert any("vmt_total_mi" in m for m in report.check(METRICS).violations)


def test_metrics_service_rate_tampered(copy):
    m = json.loads((copy / "metrics.json").read_text())
    m["service_rate_pct"] += 0.5
    (copy / "metrics.json").write_text(json.dumps(m))
    report = audit_run(copy)
    assert _failing(report) == {FILES, METRICS}  # FILES: metrics.json is not the file the run wrote
    assert report.check(FILES).violations == ["metrics.json: not the file this run wrote (sha256 differs from run.json's)"]
    assert any("service_rate_pct" in v for v in report.check(METRICS).violations)


def test_walk_beyond_max_in_rp(copy):
    req = _read(copy, "requests")
    i = int(np.flatnonzero(req["status"] == "served")[5])
    req.loc[i, "walk_pickup_m"] = 120.0
    _write(req, copy, "requests")
    report = audit_run(copy)
    rid = int(req.loc[i, "request_id"])
    msgs = report.check(WALKING).violations
    assert any(f"request {rid}: walk_pickup_m 120 m > max_walk_m 0" in m for m in msgs), msgs


def test_missing_file(copy):
    (copy / "stops.parquet").unlink()
    with pytest.raises(StarsError, match="stops.parquet"):
        audit_run(copy)


def test_missing_column(copy):
    _write(_read(copy, "vehicles").drop(columns=["capacity"]), copy, "vehicles")
    with pytest.raises(StarsError, match="vehicles.parquet.*capacity"):
        audit_run(copy)


def test_unreadable_file(copy):
    (copy / "edges.parquet").write_bytes(b"not a parquet file")
    with pytest.raises(StarsError, match="edges.parquet"):
        audit_run(copy)


def test_cli_audit(run_dir, copy):
    from typer.testing import CliRunner

    from starsplus.cli import app

    ok = CliRunner().invoke(app, ["audit", str(run_dir)])
    assert ok.exit_code == 0, ok.output
    assert "audit passed" in ok.output
    veh = _read(copy, "vehicles")
    veh.loc[0, "distance_m"] += 500.0
    _write(veh, copy, "vehicles")
    bad = CliRunner().invoke(app, ["audit", str(copy)])
    assert bad.exit_code == 1
    assert "audit failed" in bad.output


# --------------------------------------------------------------------------------------------
# a hand-made run directory (no simulator): nodes 10 -> 20 -> 30 -> 10, plus 20 -> 10


def _tiny(tmp_path: Path, *, max_walk_m: float = 0.0) -> Path:
    d = tmp_path / "tiny"
    d.mkdir()
    pd.DataFrame({"node_id": [10, 20, 30], "lat": [0.0, 0.0, 0.001], "lon": [0.0, 0.001, 0.001]}).to_parquet(
        d / "nodes.parquet")
    pd.DataFrame({"source": [10, 20, 30, 20], "target": [20, 30, 10, 10],
                  "length_m": [100.0, 150.0, 300.0, 120.0],
                  "travel_time_s": [10.0, 15.0, 30.0, 12.0]}).to_parquet(d / "edges.parquet")
    # vehicle 0 at 10: picks up r1 at 10 (t=5), drops at 30 (10->20->30: 25 s, 250 m),
    # then rebalances to 10 (30 s, 300 m). Vehicle 1 stays at 20. Request 2 is rejected.
    stops = pd.DataFrame({
        "vehicle_id": pd.array([0, 0, 0, 0, 1], dtype="int32"),
        "seq": pd.array([0, 1, 2, 3, 0], dtype="int32"),
        "node": [10, 10, 30, 10, 20],
        "arrival_time": [0.0, 0.0, 30.0, 60.0, 0.0],
        "departure_time": [0.0, 5.0, 30.0, np.nan, np.nan],
        "kind": ["start", "pickup", "dropoff", "rebalance", "start"],
        "request_id": pd.array([None, 1, 1, None, None], dtype="Int64"),
        "passengers": pd.array([0, 2, -2, 0, 0], dtype="int32"),
    })
    stops.to_parquet(d / "stops.parquet")
    req = pd.DataFrame({
        "request_id": [1, 2], "request_time": [3.0, 4.0], "origin_node": [10, 20], "destination_node": [30, 10],
        "passengers": pd.array([2, 1], dtype="int32"), "status": ["served", "rejected"],
        "reject_reason": [None, "no_vehicle_in_range"], "vehicle_id": pd.array([0, None], dtype="Int32"),
        "pickup_node": pd.array([10, None], dtype="Int64"), "dropoff_node": pd.array([30, None], dtype="Int64"),
        "pickup_time": [5.0, np.nan], "dropoff_time": [30.0, np.nan], "walk_pickup_m": [0.0, np.nan],
        "walk_dropoff_m": [0.0, np.nan], "direct_time_s": [25.0, 12.0],
    })
    req["wait_s"] = req["pickup_time"] - req["request_time"]
    req["extra_s"] = req["dropoff_time"] - req["pickup_time"] - req["direct_time_s"]
    req["total_delay_s"] = req["wait_s"] + req["extra_s"]
    req.to_parquet(d / "requests.parquet")
    pd.DataFrame({
        "vehicle_id": pd.array([0, 1], dtype="int32"), "capacity": pd.array([4, 4], dtype="int32"),
        "initial_node": [10, 20], "distance_m": [550.0, 0.0], "distance_occupied_m": [250.0, 0.0],
        "distance_empty_m": [300.0, 0.0], "distance_rebalance_m": [300.0, 0.0],
        "passenger_distance_m": [500.0, 0.0], "hold_s": [5.0, 0.0],
        "served_requests": pd.array([1, 0], dtype="int32"),
    }).to_parquet(d / "vehicles.parquet")
    metrics = {"n_requests": 2, "n_served": 1, "n_rejected": 1, "service_rate_pct": 50.0, "t_wait_s": 2.0,
               "t_extra_s": 0.0, "t_total_s": 2.0, "w_pick_m": 0.0, "w_drop_m": 0.0,
               "vmt_total_mi": 550.0 / 1609.344, "rejected_by_reason": {"no_vehicle_in_range": 1}}
    (d / "metrics.json").write_text(json.dumps(metrics))
    run = {"config": {"constraints": {"max_extra_s": None}},
           "resolved": {"max_wait_s": 300.0, "max_total_delay_s": 600.0, "max_walk_m": max_walk_m,
                        "walk_speed_mps": 1.4, "compute_delay_s": 0.0},
           "demand": {"requests": 2}}
    (d / "run.json").write_text(json.dumps(run))
    return d


def test_tiny_passes(tmp_path):
    report = audit_run(_tiny(tmp_path))
    assert report.ok, [v for c in report.checks for v in c.violations]
    assert report.summary.startswith("2 requests, 2 vehicles, 5 stops checked")


def test_tiny_wrong_leg_time(tmp_path):
    d = _tiny(tmp_path)
    stops = pd.read_parquet(d / "stops.parquet")
    stops.loc[2, ["arrival_time", "departure_time"]] = [26.0, 26.0]  # 10 -> 30 takes 25 s, not 21
    stops.to_parquet(d / "stops.parquet")
    report = audit_run(d)
    msgs = report.check(CONTINUITY).violations
    assert msgs == [
        "vehicle 0 seq 1 -> 2: leaves node 10 at 5 s and reaches node 30 at 26 s (21 s), the shortest time is 25 s",
        "vehicle 0 seq 2 -> 3: leaves node 30 at 26 s and reaches node 10 at 60 s (34 s), the shortest time is 30 s",
    ]
    assert not report.check(STOPS).ok  # dropoff row arrival no longer equals dropoff_time


def test_tiny_capacity_and_direct(tmp_path):
    d = _tiny(tmp_path)
    veh = pd.read_parquet(d / "vehicles.parquet")
    veh["capacity"] = pd.array([1, 4], dtype="int32")
    veh.to_parquet(d / "vehicles.parquet")
    req = pd.read_parquet(d / "requests.parquet")
    req.loc[1, "direct_time_s"] = 11.0  # 20 -> 10 is 12 s
    req.to_parquet(d / "requests.parquet")
    report = audit_run(d)
    assert report.check(CAPACITY).violations == ["vehicle 0 seq 1: 2 passengers on board, capacity 1"]
    assert report.check(TIME_WINDOWS).violations == [
        "request 2: direct_time_s 11 but the shortest time 20 -> 10 is 12 s"]


def test_tiny_distances(tmp_path):
    d = _tiny(tmp_path)
    veh = pd.read_parquet(d / "vehicles.parquet")
    veh.loc[0, "passenger_distance_m"] = 250.0  # two riders over 250 m: 500
    veh.loc[0, "hold_s"] = 0.0
    veh.loc[1, "served_requests"] = 1
    veh.to_parquet(d / "vehicles.parquet")
    report = audit_run(d)
    assert _failing(report) == {DISTANCES}
    msgs = report.check(DISTANCES).violations
    assert len(msgs) == 3
    assert msgs[0].startswith("vehicle 0: passenger_distance_m 250.0 but its route measures 500.0")


def test_tiny_rpmp_walks(tmp_path):
    d = _tiny(tmp_path, max_walk_m=200.0)
    req = pd.read_parquet(d / "requests.parquet")
    # the rider walks 10 -> 20 (100 m, undirected), boards at 20 and rides 20 -> 30
    req.loc[0, ["pickup_node", "walk_pickup_m"]] = [20, 100.0]
    req.to_parquet(d / "requests.parquet")
    stops = pd.read_parquet(d / "stops.parquet")
    stops.loc[1, "node"] = 20
    stops.loc[1, ["arrival_time", "departure_time"]] = [10.0, 80.0]  # rider ready at 3 + 100 / 1.4 = 74.4
    stops.loc[2, ["arrival_time", "departure_time"]] = [95.0, 95.0]
    stops.loc[3, "arrival_time"] = 125.0
    stops.to_parquet(d / "stops.parquet")
    report = audit_run(d)
    assert report.check(WALKING).ok, report.check(WALKING).violations
    assert report.check(CONTINUITY).ok, report.check(CONTINUITY).violations

    stops.loc[1, "departure_time"] = 60.0  # leaves before the rider can be there
    stops.loc[2, ["arrival_time", "departure_time"]] = [75.0, 75.0]
    stops.loc[3, "arrival_time"] = 105.0
    stops.to_parquet(d / "stops.parquet")
    req.loc[0, "walk_pickup_m"] = 90.0  # and the walk is not the shortest (100 m)
    req.to_parquet(d / "requests.parquet")
    msgs = audit_run(d).check(WALKING).violations
    assert any("walk_pickup_m 90 m but the shortest walk is 100 m" in m for m in msgs), msgs
    assert any("before the rider can have walked there" in m for m in msgs), msgs


def test_tiny_unknown_node_and_missing_key(tmp_path):
    d = _tiny(tmp_path)
    stops = pd.read_parquet(d / "stops.parquet")
    stops.loc[3, "node"] = 99
    stops.to_parquet(d / "stops.parquet")
    report = audit_run(d)
    assert any("node 99 is not a network node" in m for m in report.check(CONTINUITY).violations)
    run = json.loads((d / "run.json").read_text())
    del run["resolved"]["max_wait_s"]
    (d / "run.json").write_text(json.dumps(run))
    with pytest.raises(StarsError, match=r"run\.json.*resolved\.max_wait_s"):
        audit_run(d)


def test_tiny_limits_from_a_batch_decision(tmp_path):
    """run.json's resolved.limits_from moves where the audit starts T_wait (the batch's decision); a
    malformed one is refused, naming run.json and the key."""
    d = _tiny(tmp_path)
    assert audit_run(d).ok
    run = json.loads((d / "run.json").read_text())
    req = pd.read_parquet(d / "requests.parquet")
    served = req[req["status"] == "served"]
    # limits from a decision long before every request: each served wait is then over T_wait
    run["resolved"]["limits_from"] = {"interval_s": 1e9, "compute_delay_s": -1e9, "intervals": 0}
    (d / "run.json").write_text(json.dumps(run))
    msgs = [m for m in audit_run(d).check(TIME_WINDOWS).violations if "from its batch's decision" in m]
    assert sum("> max_wait_s" in m for m in msgs) == len(served), msgs[:3]
    assert sum("> max_total_delay_s" in m for m in msgs) == len(served), msgs[:3]
    run["resolved"]["limits_from"] = {"interval_s": 30}
    (d / "run.json").write_text(json.dumps(run))
    with pytest.raises(StarsError, match=r"run\.json.*limits_from"):
        audit_run(d)
