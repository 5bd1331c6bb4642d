"""The tables of a run directory, made from a simulation's final state (nothing is written).

:func:`run_tables` turns a :class:`~starsplus.sim.pipeline.ScenarioRun` into the
:class:`~starsplus.rundir.write.RunTables` that :func:`~starsplus.rundir.write.write_tables`
writes: ``requests``, ``stops``, ``vehicles``, ``nodes``, ``edges`` (columns in
:mod:`starsplus.rundir.schema`), the metrics and ``run.json``'s contents.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pandas as pd

from starsplus.model.fleet import K_PICKUP, log_order, vehicle_legs
from starsplus.model.layouts import C_LOG_ROWS, RequestStatus
from starsplus.oracle.walknet import walk_tables
from starsplus.rundir.metrics import compute_metrics
from starsplus.rundir.write import RunTables, run_json_text
from starsplus.sim.pipeline import ScenarioRun
from starsplus.dispatch.state import Simulation
from starsplus.types import REJECT_REASON_NAMES, STOP_KIND_NAMES, Network, Requests

__all__ = ["request_table", "run_tables", "stop_table", "vehicle_table"]


def request_table(sim: Simulation, net: Network, requests: Requests) -> pd.DataFrame:
    """The rows of ``requests.parquet``: one per request, in input order.

    Node columns hold the network's node ids; times are seconds, walks metres; a rejected request
    has its ``reject_reason`` and no vehicle, pickup or dropoff. ``wait_s``, ``extra_s`` and
    ``total_delay_s`` are derived from the times (NaN when rejected).
    """
    rq = sim.rq
    ids = net.node_ids
    served = rq.status == RequestStatus.DELIVERED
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


def stop_table(sim: Simulation, net: Network, requests: Requests) -> tuple[pd.DataFrame, np.ndarray]:
    """The rows of ``stops.parquet`` (the stop log, per vehicle in driving order, ``seq`` from 0).

    Returns
    -------
    stops : pandas.DataFrame
        One row per logged stop: node id, arrival and departure times and ``hold_s`` (seconds), kind,
        request id (NA for none) and passengers (+boarding, -alighting).
    order : numpy.ndarray
        The permutation of the log rows that gives this order (for :func:`vehicle_table`).
    """
    f = sim.fleet
    n = int(f.counters[C_LOG_ROWS])
    order = log_order(f)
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
    """The rows of ``vehicles.parquet``: one per vehicle, distances in metres, ``hold_s`` in seconds.

    ``order`` is the log-row order returned by :func:`stop_table`.
    """
    f = sim.fleet
    legs = vehicle_legs(f, sim.next_hop_to, net.indptr, net.indices, net.length_m, order)
    served = np.bincount(sim.rq.vehicle[sim.rq.status == RequestStatus.DELIVERED], minlength=f.cap.shape[0])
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


def run_tables(run: ScenarioRun) -> RunTables:
    """The tables and metrics of a simulated scenario (nothing is written).

    ``run_info`` is taken as JSON gives it back (what :class:`~starsplus.rundir.read.RunDir` reads),
    with ``timings_s`` ``output`` (making the tables) and ``total`` (since the run began) added.
    """
    t_start = time.perf_counter()
    sim, net, requests, run_info = run.sim, run.network, run.requests, run.run_info
    req_df = request_table(sim, net, requests)
    stops_df, order = stop_table(sim, net, requests)
    veh_df = vehicle_table(sim, net, order)
    batches = pd.DataFrame(sim.batch_log) if sim.batch_log else None
    nodes = pd.DataFrame({"node_id": net.node_ids, "lat": net.lat, "lon": net.lon})
    edges = pd.DataFrame({"source": net.node_ids[net.edge_sources], "target": net.node_ids[net.indices],
                          "length_m": net.length_m, "travel_time_s": net.travel_time_s})
    metrics = compute_metrics(req_df, veh_df, stops_df, run_info["horizon_s"],
                              speed_mps=run_info["resolved"]["speed_mph"] * 1609.344 / 3600.0,
                              period_s=run_info["demand"].get("period_s"))
    info = json.loads(run_json_text(run_info))
    t_end = time.perf_counter()
    info["timings_s"].update({"output": t_end - t_start, "total": t_end - run.t0})
    walk = walk_tables(net, run.walk) if run.walk is not None else {}
    return RunTables(req_df, stops_df, veh_df, nodes, edges, batches, metrics, info, walk)
