"""A run directory, loaded for reading: its tables, its JSON files and the node coordinates.

Everything in :mod:`starsplus.report` works from run directories alone (the seam of the
design): a run made today can be reported or compared next year. Missing or damaged files
raise :class:`~starsplus.errors.StarsError` naming the file (the audit's readers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from ..audit.read import EDGE_COLUMNS, REQUEST_COLUMNS, STOP_COLUMNS, VEHICLE_COLUMNS, read_json, read_table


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
            from ..errors import StarsError

            raise StarsError("not a run directory (no such folder)", source=str(self.path))
        if not self.label:
            self.label = str(self.run.get("config", {}).get("name") or self.path.name)

    @cached_property
    def run(self) -> dict:
        return read_json(self.path, "run.json")

    @cached_property
    def metrics(self) -> dict:
        return read_json(self.path, "metrics.json")

    @cached_property
    def requests(self) -> pd.DataFrame:
        return read_table(self.path, "requests.parquet", REQUEST_COLUMNS)

    @cached_property
    def stops(self) -> pd.DataFrame:
        return read_table(self.path, "stops.parquet", STOP_COLUMNS + ("hold_s",))

    @cached_property
    def vehicles(self) -> pd.DataFrame:
        return read_table(self.path, "vehicles.parquet", VEHICLE_COLUMNS)

    @cached_property
    def nodes(self) -> pd.DataFrame:
        return read_table(self.path, "nodes.parquet", ("node_id", "lat", "lon"))

    @cached_property
    def edges(self) -> pd.DataFrame:
        return read_table(self.path, "edges.parquet", EDGE_COLUMNS)

    @property
    def config(self) -> dict:
        return self.run.get("config", {})

    @property
    def horizon_s(self) -> float:
        """The end of the run (seconds): the demand horizon of ``run.json``, or the last stop after it
        (vehicles deliver their riders after the last request)."""
        from .series import end_of_run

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

    def lonlat(self, node_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Longitude and latitude (degrees) of network node ids; NaN for ids not in ``nodes.parquet``."""
        nodes = self.nodes
        ids = nodes["node_id"].to_numpy()
        order = np.argsort(ids, kind="stable")
        q = np.asarray(node_ids, dtype=np.float64)
        ok = np.isfinite(q)
        qi = np.where(ok, q, 0).astype(ids.dtype)
        pos = np.clip(np.searchsorted(ids[order], qi), 0, max(len(ids) - 1, 0))
        hit = ok & (ids[order][pos] == qi) if len(ids) else np.zeros(q.shape, bool)
        row = order[pos]
        lon = np.where(hit, nodes["lon"].to_numpy()[row], np.nan)
        lat = np.where(hit, nodes["lat"].to_numpy()[row], np.nan)
        return lon, lat

    def street_segments(self) -> np.ndarray:
        """The street network as segments ``(k, 2, 2)`` of (lon, lat), each two-way street once."""
        e = self.edges
        a = e["source"].to_numpy()
        b = e["target"].to_numpy()
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keep = ~pd.DataFrame({"lo": lo, "hi": hi}).duplicated().to_numpy()
        lon_a, lat_a = self.lonlat(lo[keep])
        lon_b, lat_b = self.lonlat(hi[keep])
        return np.stack([np.c_[lon_a, lat_a], np.c_[lon_b, lat_b]], axis=1)


def load_runs(paths: list[Path | str], labels: list[str] | None = None) -> list[RunDir]:
    """Run directories with unique labels: given ones, else the scenario names, else the folder names."""
    if labels is not None and len(labels) != len(paths):
        from ..errors import StarsError

        raise StarsError(f"{len(labels)} labels for {len(paths)} run directories", source="--label")
    runs = [RunDir(Path(p), labels[i] if labels else "") for i, p in enumerate(paths)]
    for naming in (lambda r: r.path.name, lambda r: f"{r.path.parent.name}/{r.path.name}", lambda r: str(r.path)):
        if len({r.label for r in runs}) == len(runs) or labels:
            break
        for r in runs:
            r.label = naming(r)
    return runs
