"""The run directory: the seam between the simulator and everything that reads its results.

Files (see docs/outputs.md): ``requests.parquet``, ``stops.parquet``, ``vehicles.parquet``,
``nodes.parquet``, ``edges.parquet``, ``metrics.json``, ``run.json``. Node ids in the tables are
the network's own ids (``nodes.parquet``), times are seconds since the scenario start. Writing is
deterministic: the same run gives byte-identical files (timings live only in ``run.json``), and
atomic: a folder holds one complete run or what it held before (:mod:`starsplus.rundir.atomic`).
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from starsplus.config import ScenarioConfig
from starsplus.datadir import resolve_path
from starsplus.model.fleet import K_PICKUP, log_order, vehicle_legs
from starsplus.model.layouts import C_LOG_ROWS, RequestStatus
from starsplus.oracle.walknet import walk_tables
from starsplus.rundir.atomic import manifest, partial_dir, refuse_foreign, replace_dir
from starsplus.rundir.metrics import compute_metrics
from starsplus.sim.pipeline import ScenarioRun, simulate_scenario
from starsplus.sim.simulate import Simulation
from starsplus.types import REJECT_REASON_NAMES, STOP_KIND_NAMES, Network, Requests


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


def _write(df: pd.DataFrame, path: Path) -> None:
    df.to_parquet(path, index=False, compression="zstd")


#: the walking network's tables of a run directory, when the run had its own (``[walk]``)
WALK_TABLES = ("walk_nodes", "walk_edges", "walk_links")


@dataclass
class RunTables:
    """The contents of a run directory, in memory: its tables, metrics and run information.

    Attributes
    ----------
    requests, stops, vehicles, nodes, edges : pandas.DataFrame
        The tables of ``requests.parquet`` ... ``edges.parquet`` (columns in :mod:`starsplus.rundir.schema`).
    batches : pandas.DataFrame or None
        Per-batch records of the dispatchers that keep them (the ILP), else None.
    metrics : dict
        What ``metrics.json`` holds (:func:`starsplus.rundir.metrics.compute_metrics`).
    run_info : dict
        What ``run.json`` holds, as JSON values (``timings_s`` in seconds).
    walk : dict of str to pandas.DataFrame
        With a walking network of its own (``[walk]``): ``walk_nodes``, ``walk_edges`` and
        ``walk_links`` (:func:`starsplus.oracle.walknet.walk_tables`), written as ``<name>.parquet``;
        empty otherwise.
    """

    requests: pd.DataFrame
    stops: pd.DataFrame
    vehicles: pd.DataFrame
    nodes: pd.DataFrame
    edges: pd.DataFrame
    batches: pd.DataFrame | None
    metrics: dict
    run_info: dict
    walk: dict[str, pd.DataFrame] = field(default_factory=dict)


def run_json_text(run_info: dict) -> str:
    """The text of ``run.json`` (sorted keys; values JSON cannot hold are written as text)."""
    return json.dumps(run_info, indent=2, sort_keys=True, default=str) + "\n"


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


def write_tables(out_dir: str | Path, tables: RunTables) -> Path:
    """Write a run directory, whole or not at all; returns its path.

    The files are written into a hidden sibling and moved into place when complete, replacing an
    earlier run there (:mod:`starsplus.rundir.atomic`): a run killed while writing leaves the
    folder as it was. ``run.json``, written last, lists the other files with their sizes and
    sha256. The same tables give byte-identical files. ``run.json``'s ``timings_s`` ``output`` and
    ``total`` also count the time spent writing (seconds); ``tables.run_info`` is left as it is.

    Raises
    ------
    StarsError
        When ``out_dir`` exists and is not a run directory (it would be replaced).
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    refuse_foreign(out)
    tmp = partial_dir(out)
    try:
        _write(tables.requests, tmp / "requests.parquet")
        if tables.batches is not None:  # per-batch ILP records; they carry timings, so (like run.json) they vary
            _write(tables.batches, tmp / "batches.parquet")
        _write(tables.stops, tmp / "stops.parquet")
        _write(tables.vehicles, tmp / "vehicles.parquet")
        _write(tables.nodes, tmp / "nodes.parquet")
        _write(tables.edges, tmp / "edges.parquet")
        for name, table in sorted(tables.walk.items()):  # the walking network walked on (``[walk]``)
            _write(table, tmp / f"{name}.parquet")
        (tmp / "metrics.json").write_text(json.dumps(tables.metrics, indent=2, sort_keys=True) + "\n")
        info = dict(tables.run_info)
        info["files"] = manifest(tmp)
        timings = dict(info.get("timings_s", {}))
        spent = time.perf_counter() - t_start
        for key in ("output", "total"):
            timings[key] = timings.get(key, 0.0) + spent
        info["timings_s"] = timings
        (tmp / "run.json").write_text(run_json_text(info))  # the only file that carries timings
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def run_scenario(cfg: ScenarioConfig, base: Path, out_dir: str | Path | None = None,
                 progress: Callable[[int, int, float], None] | None = None,
                 log: Callable[[str], None] | None = None) -> tuple[dict, Path]:
    """Simulate a scenario and write its run directory.

    Parameters
    ----------
    cfg : ScenarioConfig
        The validated scenario.
    base : Path
        The folder relative paths of the scenario are taken from.
    out_dir : str or Path, optional
        The run directory (default: the config's ``output.dir``, relative to the current folder).
    progress, log : callable, optional
        As for :func:`starsplus.sim.pipeline.simulate_scenario`.

    Returns
    -------
    tuple of (dict, Path)
        The metrics and the run directory.
    """
    out = Path(out_dir) if out_dir is not None else resolve_path(cfg.output.dir, base=Path.cwd())
    refuse_foreign(out)  # before simulating, not after
    checkpoint = checkpoint_of(out)
    tables = run_tables(simulate_scenario(cfg, base, progress, log, checkpoint))
    written = write_tables(out, tables)
    checkpoint.unlink(missing_ok=True)  # written: nothing left to resume
    return tables.metrics, written


def checkpoint_of(run_dir: str | Path) -> Path:
    """The checkpoint file of the run directory ``run_dir`` (``output.checkpoint_s``): beside it."""
    out = Path(run_dir)
    return out.with_name(out.name + ".checkpoint")
