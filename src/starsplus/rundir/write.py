"""The run directory: the seam between the simulator and everything that reads its results.

Files (see docs/outputs.md): ``requests.parquet``, ``stops.parquet``, ``vehicles.parquet``,
``nodes.parquet``, ``edges.parquet``, ``metrics.json``, ``run.json``. Node ids in the tables are
the network's own ids (``nodes.parquet``), times are seconds since the scenario start. The tables
are made from a simulation's state by :mod:`starsplus.run.tables`; this module writes them. Writing is
deterministic: the same run gives byte-identical files (timings live only in ``run.json``), and
atomic: a folder holds one complete run or what it held before (:mod:`starsplus.rundir.atomic`).
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from starsplus.rundir.atomic import manifest, partial_dir, refuse_foreign, replace_dir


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
