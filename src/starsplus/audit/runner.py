"""The audit's entry point: read a run directory, run the checks, return the report."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from starsplus.audit.checks import _Audit
from starsplus.audit.paths import _build_graph, _walk_graph
from starsplus.audit.read import (
    EDGE_COLUMNS,
    NODE_COLUMNS,
    REQUEST_COLUMNS,
    STOP_COLUMNS,
    VEHICLE_COLUMNS,
    _number,
    file_violations,
    read_json,
    read_table,
)
from starsplus.audit.report import FILES, WALKING, AuditReport
from starsplus.errors import StarsError


def audit_run(run_dir: str | Path) -> AuditReport:
    """Audit a run directory; see the package docstring (:mod:`starsplus.audit`) for the checks.

    Raises
    ------
    StarsError
        When a file is missing or unreadable, or lacks a column or key the audit needs.
    """
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise StarsError("run directory not found", source=str(run_dir))
    req_df = read_table(run_dir, "requests.parquet", REQUEST_COLUMNS)
    stops_df = read_table(run_dir, "stops.parquet", STOP_COLUMNS)
    veh_df = read_table(run_dir, "vehicles.parquet", VEHICLE_COLUMNS)
    nodes_df = read_table(run_dir, "nodes.parquet", NODE_COLUMNS)
    edges_df = read_table(run_dir, "edges.parquet", EDGE_COLUMNS)
    metrics = read_json(run_dir, "metrics.json")
    run_info = read_json(run_dir, "run.json")
    run_path, met_path = run_dir / "run.json", run_dir / "metrics.json"
    limits: dict[str, Any] = {k: _number(run_info, f"resolved.{k}", run_path)
              for k in ("max_wait_s", "max_total_delay_s", "max_walk_m", "walk_speed_mps")}
    limits["limits_from"] = _limits_from(run_info, run_path)
    max_extra = (run_info.get("config", {}).get("constraints", {}) or {}).get("max_extra_s")
    n_demand = _number(run_info, "demand.requests", run_path)

    index, net = _build_graph(nodes_df, edges_df, run_dir)
    own_walk = _walk_graph(run_dir, index, nodes_df)  # the walking network of [walk], when the run had one
    if own_walk is not None:
        net.walk, net.walk_n, link_problems = own_walk
    period = (run_info.get("demand") or {}).get("period_s")
    period_s = None if period is None else _number(run_info, "demand.period_s", run_path)
    a = _Audit(req_df, stops_df, veh_df, index, net, limits, max_extra, n_demand, metrics, met_path, period_s)
    a.checks[FILES].violations.extend(file_violations(run_dir, run_info))  # one run, each file as written
    if own_walk is not None:
        a.checks[WALKING].violations.extend(link_problems)
    checks = a.run()
    summary = (f"{len(req_df):,} requests, {len(veh_df):,} vehicles, {len(stops_df):,} stops checked "
               f"({a.n_legs:,} legs, network of {net.n:,} nodes)")
    return AuditReport(run_dir, checks, summary, time.perf_counter() - t0)


def _limits_from(run_info: dict, run_path: Path) -> dict[str, float] | None:
    """run.json's ``resolved.limits_from`` (the limits count from a batch's decision), checked; None: absent."""
    lf = (run_info.get("resolved") or {}).get("limits_from")
    if lf is None:
        return None
    keys = ("interval_s", "compute_delay_s", "intervals")
    if not isinstance(lf, dict) or not all(isinstance(lf.get(k), (int, float)) for k in keys) or lf["interval_s"] <= 0:
        raise StarsError(f"resolved.limits_from must hold the numbers {', '.join(keys)} (interval_s > 0), "
                         f"got {lf!r}", source=str(run_path))
    return {k: float(lf[k]) for k in keys}
