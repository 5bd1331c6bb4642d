"""Reading a run directory: its parquet tables and JSON files, and column values as arrays.

Each reader raises :class:`~starsplus.errors.StarsError` naming the file when it is missing,
unreadable, or lacks a column or key the audit needs. The ``*_COLUMNS`` constants are the
columns the audit reads from each table; :data:`STOP_KINDS` are the valid ``kind`` values of
``stops.parquet``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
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
    """The parquet table ``run_dir / name``, checked to hold ``columns``.

    Raises
    ------
    StarsError
        Naming the file when it is missing, unreadable, or lacks one of ``columns``.
    """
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
    """The JSON object in ``run_dir / name``.

    Raises
    ------
    StarsError
        Naming the file when it is missing, not valid JSON, or not an object.
    """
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


def _key(data: dict, dotted: str, source: Path):
    node = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise StarsError(f"missing key {dotted}", source=str(source))
        node = node[part]
    return node


def _number(data: dict, dotted: str, source: Path) -> float:
    value = _key(data, dotted, source)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StarsError(f"key {dotted} must be a number (got {value!r})", source=str(source))
    return float(value)


def _floats(s: pd.Series) -> np.ndarray:
    return pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)


def _ints(s: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """Integer values (0 where missing or not an integer) and the mask of valid ones."""
    f = pd.to_numeric(s, errors="coerce")
    if pd.api.types.is_integer_dtype(f.dtype):
        valid = ~f.isna().to_numpy()
        return f.to_numpy(dtype=np.int64, na_value=0), valid
    x = f.to_numpy(dtype=np.float64, na_value=np.nan)
    valid = np.isfinite(x) & (x == np.round(x))
    return np.where(valid, x, 0).astype(np.int64), valid


def _strings(s: pd.Series) -> np.ndarray:
    return s.astype(object).where(s.notna(), None).to_numpy(dtype=object)


def file_violations(run_dir: Path, run_info: dict) -> list[str]:
    """The files ``run.json`` lists (``files``: bytes and sha256) that are missing or changed.

    The audit's own check, independent of the reader's (which compares sizes only): one line per
    file that is not the one the run wrote. A run directory written before the manifest existed
    lists nothing and passes.
    """
    files = run_info.get("files") or {}
    bad = []
    for name, want in sorted(files.items()):
        path = run_dir / name
        if not path.is_file():
            bad.append(f"{name}: listed in run.json but missing")
            continue
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        if h.hexdigest() != want.get("sha256"):
            bad.append(f"{name}: not the file this run wrote (sha256 differs from run.json's)")
    return bad
