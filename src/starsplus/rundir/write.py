"""The run directory: the seam between the simulator and everything that reads its results.

Files (see the README, 'Outputs'): ``requests.parquet``, ``stops.parquet``, ``vehicles.parquet``,
``nodes.parquet``, ``edges.parquet``, ``metrics.json``, ``run.json``. Node ids in the tables are
the network's own ids (``nodes.parquet``), times are seconds since the scenario start. Writing is
deterministic: the same run gives byte-identical files (timings live only in ``run.json``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd
from numba import njit

from starsplus.model.fleet import K_DROPOFF, K_PICKUP, K_ROAM
from starsplus.model.layouts import C_LOG_ROWS, DELIVERED
from starsplus.oracle.query import path_length
from starsplus.rundir.metrics import compute_metrics
from starsplus.sim.simulate import Simulation
from starsplus.types import REJECT_REASON_NAMES, STOP_KIND_NAMES, Network, Requests


@njit(cache=True)
def leg_lengths(next_hop_to, indptr, indices, length_m, veh, node, kind, pas, arr, dep, n_vehicles):
    """Per vehicle: distance, occupied distance, passenger distance, rebalancing distance (m), hold (s).

    Rows must be grouped by vehicle in driving order. Each leg between consecutive rows is a
    shortest path (the simulator logs a waypoint wherever a vehicle changed course).
    """
    out = np.zeros((n_vehicles, 5))
    onboard = 0
    for k in range(veh.shape[0]):
        v = veh[k]
        if k == 0 or veh[k - 1] != v:
            onboard = 0
        else:
            d = path_length(next_hop_to, indptr, indices, length_m, node[k - 1], node[k])
            out[v, 0] += d
            if onboard > 0:
                out[v, 1] += d
                out[v, 2] += d * onboard
            elif kind[k] == K_ROAM:
                out[v, 3] += d
        if kind[k] == K_PICKUP and dep[k] == dep[k]:
            out[v, 4] += dep[k] - arr[k]
        if kind[k] == K_PICKUP or kind[k] == K_DROPOFF:
            onboard += pas[k]
    return out


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def request_table(sim: Simulation, net: Network, requests: Requests) -> pd.DataFrame:
    rq = sim.rq
    ids = net.node_ids
    served = rq.status == DELIVERED
    reason = np.array([REJECT_REASON_NAMES.get(int(x)) for x in range(max(REJECT_REASON_NAMES) + 1)], dtype=object)
    df = pd.DataFrame({
        "request_id": requests.request_id.astype(np.int64),
        "request_time": rq.time,
        "origin_node": ids[rq.origin],
        "destination_node": ids[rq.dest],
        "passengers": rq.pas.astype(np.int32),
        "status": np.where(served, "served", "rejected"),
        "reject_reason": np.where(served, None, reason[rq.reason]),
        "vehicle_id": pd.array(np.where(served, rq.vehicle, -1), dtype="Int32"),
        "pickup_node": pd.array(np.where(served, ids[rq.pickup_node], -1), dtype="Int64"),
        "dropoff_node": pd.array(np.where(served, ids[rq.dropoff_node], -1), dtype="Int64"),
        "pickup_time": np.where(served, rq.board_time, np.nan),
        "dropoff_time": np.where(served, rq.drop_time, np.nan),
        "walk_pickup_m": np.where(served, rq.walk_pickup_m, np.nan),
        "walk_dropoff_m": np.where(served, rq.walk_dropoff_m, np.nan),
        "direct_time_s": rq.direct,
    })
    for col in ("vehicle_id", "pickup_node", "dropoff_node"):
        df.loc[~served, col] = pd.NA
    df["wait_s"] = df["pickup_time"] - df["request_time"]
    df["extra_s"] = (df["dropoff_time"] - df["pickup_time"]) - df["direct_time_s"]
    df["total_delay_s"] = df["wait_s"] + df["extra_s"]
    return df


def stop_table(sim: Simulation, net: Network, requests: Requests) -> pd.DataFrame:
    f = sim.fleet
    n = int(f.counters[C_LOG_ROWS])
    order = np.argsort(f.log_veh[:n], kind="stable")  # rows of one vehicle are logged in driving order
    veh = f.log_veh[:n][order]
    req = f.log_req[:n][order]
    kinds = np.array([STOP_KIND_NAMES[k] for k in sorted(STOP_KIND_NAMES)], dtype=object)
    kind_codes = f.log_kind[:n][order]
    arr, dep = f.log_arr[:n][order], f.log_dep[:n][order]
    first = np.r_[True, veh[1:] != veh[:-1]]
    seq = np.arange(n) - np.maximum.accumulate(np.where(first, np.arange(n), 0))
    rid = pd.array(np.where(req >= 0, requests.request_id[np.maximum(req, 0)], 0), dtype="Int64")
    rid[req < 0] = pd.NA
    return pd.DataFrame({
        "vehicle_id": veh.astype(np.int32),
        "seq": seq.astype(np.int32),
        "node": net.node_ids[f.log_node[:n][order]],
        "arrival_time": arr,
        "departure_time": dep,
        "kind": kinds[kind_codes],
        # Transition-hold at a pickup point: the vehicle waits for its walking rider
        "hold_s": np.where(kind_codes == K_PICKUP, dep - arr, 0.0),
        "request_id": rid,
        "passengers": f.log_pass[:n][order].astype(np.int32),
    }), order


def vehicle_table(sim: Simulation, net: Network, order: np.ndarray) -> pd.DataFrame:
    f = sim.fleet
    n = int(f.counters[C_LOG_ROWS])
    sel = lambda a: a[:n][order]
    legs = leg_lengths(sim.next_hop_to, net.indptr, net.indices, net.length_m, sel(f.log_veh), sel(f.log_node),
                       sel(f.log_kind), sel(f.log_pass), sel(f.log_arr), sel(f.log_dep), f.cap.shape[0])
    served = np.bincount(sim.rq.vehicle[sim.rq.status == DELIVERED], minlength=f.cap.shape[0])
    return pd.DataFrame({
        "vehicle_id": np.arange(f.cap.shape[0], dtype=np.int32),
        "capacity": f.cap.astype(np.int32),
        "initial_node": net.node_ids[sim.initial_node],
        "distance_m": legs[:, 0],
        "distance_occupied_m": legs[:, 1],
        "distance_empty_m": legs[:, 0] - legs[:, 1],
        "distance_rebalance_m": legs[:, 3],
        "passenger_distance_m": legs[:, 2],
        "hold_s": legs[:, 4],
        "served_requests": served.astype(np.int32),
    })


def _write(df: pd.DataFrame, path: Path) -> None:
    df.to_parquet(path, index=False, compression="zstd")


def write_run(out_dir: str | Path, sim: Simulation, net: Network, requests: Requests, run_info: dict) -> dict:
    """Write the run directory; returns the metrics."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    req_df = request_table(sim, net, requests)
    stops_df, order = stop_table(sim, net, requests)
    veh_df = vehicle_table(sim, net, order)
    _write(req_df, out / "requests.parquet")
    if sim.batch_log:  # per-batch ILP records; they carry timings, so (like run.json) they vary run to run
        _write(pd.DataFrame(sim.batch_log), out / "batches.parquet")
    _write(stops_df, out / "stops.parquet")
    _write(veh_df, out / "vehicles.parquet")
    _write(pd.DataFrame({"node_id": net.node_ids, "lat": net.lat, "lon": net.lon}), out / "nodes.parquet")
    _write(pd.DataFrame({"source": net.node_ids[net.edge_sources], "target": net.node_ids[net.indices],
                         "length_m": net.length_m, "travel_time_s": net.travel_time_s}), out / "edges.parquet")
    metrics = compute_metrics(req_df, veh_df, stops_df, run_info["horizon_s"],
                              speed_mps=run_info["resolved"]["speed_mph"] * 1609.344 / 3600.0)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    (out / "run.json").write_text(json.dumps(run_info, indent=2, sort_keys=True, default=str) + "\n")
    return metrics
