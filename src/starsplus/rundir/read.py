"""A run directory, loaded for reading: its tables, its JSON files and the node coordinates.

Everything in :mod:`starsplus.analysis.report` works from run directories alone (the seam of the
design): a run made today can be reported or compared next year. Missing or damaged files
raise :class:`~starsplus.errors.StarsError` naming the file (the audit's readers); so does a folder
that is not one complete run (:func:`starsplus.rundir.atomic.check_complete`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from starsplus.rundir.atomic import check_complete
from starsplus.rundir.schema import (
    EDGE_COLUMNS,
    REQUEST_COLUMNS,
    STOP_COLUMNS,
    VEHICLE_COLUMNS,
    read_json,
    read_table,
)


@dataclass
class RunDir:
    """The files of one run directory, each read on first use.

    Parameters
    ----------
    path : Path
        The run directory.
    label : str, optional
        The name to show (default: the scenario's ``name`` from ``run.json``, else the folder name).
    """

    path: Path
    label: str = ""
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if not self.path.is_dir():
            from starsplus.errors import StarsError

            raise StarsError("not a run directory (no such folder)", source=str(self.path))
        check_complete(self.path, self.run)  # one complete run, or a one-line error naming the files
        if not self.label:
            self.label = str(self.run.get("config", {}).get("name") or self.path.name)

    @cached_property
    def run(self) -> dict:
        """``run.json``: the resolved config, demand and cleaning summary, timings (read once)."""
        return read_json(self.path, "run.json")

    @cached_property
    def metrics(self) -> dict:
        """``metrics.json``: the paper's metrics of the run."""
        return read_json(self.path, "metrics.json")

    @cached_property
    def requests(self) -> pd.DataFrame:
        """``requests.parquet``: one row per request (times in seconds, walks in metres)."""
        return read_table(self.path, "requests.parquet", REQUEST_COLUMNS)

    @cached_property
    def stops(self) -> pd.DataFrame:
        """``stops.parquet``: the vehicles' stop log, one row per stop (times in seconds)."""
        return read_table(self.path, "stops.parquet", STOP_COLUMNS + ("hold_s",))

    @cached_property
    def vehicles(self) -> pd.DataFrame:
        """``vehicles.parquet``: one row per vehicle (distances in metres, ``hold_s`` in seconds)."""
        return read_table(self.path, "vehicles.parquet", VEHICLE_COLUMNS)

    @cached_property
    def nodes(self) -> pd.DataFrame:
        """``nodes.parquet``: ``node_id``, ``lat``, ``lon`` of every network node."""
        return read_table(self.path, "nodes.parquet", ("node_id", "lat", "lon"))

    @cached_property
    def edges(self) -> pd.DataFrame:
        """``edges.parquet``: ``source``, ``target``, ``length_m``, ``travel_time_s`` of every edge."""
        return read_table(self.path, "edges.parquet", EDGE_COLUMNS)

    @property
    def config(self) -> dict:
        """The resolved scenario config the run used (``run.json``'s ``config``; empty if absent)."""
        return self.run.get("config", {})

    @property
    def horizon_s(self) -> float:
        """The end of the run (seconds): the demand horizon of ``run.json``, or the last stop after it
        (vehicles deliver their riders after the last request)."""
        return end_of_run(float(self.run.get("horizon_s") or 0.0), self.stops)

    @property
    def start(self) -> datetime | None:
        """What time 0 was (``run.json`` ``start_datetime``), or None."""
        text = self.run.get("start_datetime")
        try:
            return datetime.fromisoformat(text) if text else None
        except ValueError:
            return None

    @property
    def walking(self) -> bool:
        """True for RPMP (riders may walk to meeting points)."""
        return float(self.config.get("constraints", {}).get("max_walk_m", 0) or 0) > 0

    @cached_property
    def _node_index(self) -> pd.Index:
        return pd.Index(self.nodes["node_id"].to_numpy())

    def node_rows(self, node_ids: np.ndarray) -> np.ndarray:
        """Rows in ``nodes.parquet`` of network node ids (int64); -1 for ids not there (or NaN)."""
        q = np.asarray(node_ids)
        if q.dtype.kind == "f":
            ok = np.isfinite(q)
            rows = np.full(q.shape, -1, np.int64)
            rows[ok] = self._node_index.get_indexer(q[ok].astype(self._node_index.dtype))
            return rows
        return self._node_index.get_indexer(q).astype(np.int64)

    def lonlat(self, node_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Longitude and latitude (degrees) of network node ids; NaN for ids not in ``nodes.parquet``."""
        rows = self.node_rows(node_ids)
        hit = rows >= 0
        out = np.full(rows.shape + (2,), np.nan)
        out[hit] = self.nodes[["lon", "lat"]].to_numpy(np.float64)[rows[hit]]
        return out[..., 0], out[..., 1]

    def street_pairs(self) -> np.ndarray:
        """The streets as node-row pairs ``(k, 2)``, lower row first: each two-way street once, no
        self-loops, sorted."""
        a = self.node_rows(self.edges["source"].to_numpy())
        b = self.node_rows(self.edges["target"].to_numpy())
        ok = (a >= 0) & (b >= 0) & (a != b)
        n = max(len(self.nodes), 1)
        codes = np.unique(np.minimum(a, b)[ok] * n + np.maximum(a, b)[ok])
        return np.c_[codes // n, codes % n]

    def street_segments(self) -> np.ndarray:
        """The street network as segments ``(k, 2, 2)`` of (lon, lat), each two-way street once."""
        pairs = self.street_pairs()
        xy = self.nodes[["lon", "lat"]].to_numpy(np.float64)
        return np.stack([xy[pairs[:, 0]], xy[pairs[:, 1]]], axis=1)


def load_runs(paths: list[Path | str], labels: list[str] | None = None) -> list[RunDir]:
    """Run directories with unique labels: given ones, else the scenario names, else the folder names."""
    if labels is not None and len(labels) != len(paths):
        from starsplus.errors import StarsError

        raise StarsError(f"{len(labels)} labels for {len(paths)} run directories", source="--label")
    runs = [RunDir(Path(p), labels[i] if labels else "") for i, p in enumerate(paths)]
    for naming in (lambda r: r.path.name, lambda r: f"{r.path.parent.name}/{r.path.name}", lambda r: str(r.path)):
        if len({r.label for r in runs}) == len(runs) or labels:
            break
        for r in runs:
            r.label = naming(r)
    return runs


def end_of_run(horizon_s: float, stops: pd.DataFrame) -> float:
    """The end of the timeline (seconds): the horizon, or the last arrival or departure after it
    (the simulation goes on past the last request until every rider is delivered)."""
    last = np.nanmax(np.r_[stops["arrival_time"].to_numpy(np.float64), stops["departure_time"].to_numpy(np.float64),
                           horizon_s])
    return float(last)
