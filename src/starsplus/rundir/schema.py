"""The run-directory contract: its files, their columns, and readers that say what is wrong.

A run directory holds ``requests.parquet``, ``stops.parquet``, ``vehicles.parquet``, ``nodes.parquet``,
``edges.parquet``, ``metrics.json``, ``run.json`` and, for the ILP, ``batches.parquet``. The
``*_COLUMNS`` tuples are the columns every later command may rely on. The audit
(:mod:`starsplus.audit`) keeps its own copy of what it reads, on purpose (it must not trust the
simulator's code); ``tests/test_layering.py`` checks the two agree.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from starsplus.errors import StarsError

REQUEST_COLUMNS = ("request_id", "request_time", "origin_node", "destination_node", "passengers", "status",
                   "reject_reason", "vehicle_id", "pickup_node", "dropoff_node", "pickup_time", "dropoff_time",
                   "walk_pickup_m", "walk_dropoff_m", "direct_time_s", "wait_s", "extra_s", "total_delay_s")
STOP_COLUMNS = ("vehicle_id", "seq", "node", "arrival_time", "departure_time", "kind", "request_id", "passengers")
VEHICLE_COLUMNS = ("vehicle_id", "capacity", "initial_node", "distance_m", "distance_occupied_m", "distance_empty_m",
                   "distance_rebalance_m", "passenger_distance_m", "hold_s", "served_requests")
NODE_COLUMNS = ("node_id",)
EDGE_COLUMNS = ("source", "target", "length_m", "travel_time_s")
STOP_KINDS = ("start", "pickup", "dropoff", "rebalance", "waypoint", "deactivate", "idle")


def read_table(run_dir: Path, name: str, columns: Iterable[str]) -> pd.DataFrame:
    """Read the parquet table ``name`` of ``run_dir``; it must have ``columns``."""
    path = run_dir / name
    if not path.is_file():
        raise StarsError("file missing from the run directory", source=str(path))
    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # noqa: BLE001  (pyarrow raises many types for a damaged file)
        raise StarsError(f"cannot read parquet file: {exc}", source=str(path)) from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise StarsError(f"missing column(s) {', '.join(missing)}", source=str(path))
    return df


def read_json(run_dir: Path, name: str) -> dict:
    """Read the JSON object ``name`` of ``run_dir``."""
    path = run_dir / name
    if not path.is_file():
        raise StarsError("file missing from the run directory", source=str(path))
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StarsError(f"cannot read JSON: {exc}", source=str(path)) from None
    if not isinstance(data, dict):
        raise StarsError("expected a JSON object", source=str(path))
    return data
