"""The tables of an experiment: each cell's values, the paper's beside them, means over seeds.

:func:`table_rows` reads one row per cell (its metrics, timings and the paper's value where the
grid maps onto one of the paper's tables); :func:`aggregate` folds the cells that differ only in
their seed (``seeds = [...]`` in a grid) into one row with each metric's mean, least and largest
value; :func:`tabulate` writes the Markdown table (mean and range when there are seeds);
:func:`tabulate_regions` the table by region of origin.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from starsplus.analysis.grid import SEED_AXIS, Cell
from starsplus.datadir import data_dir

DEFAULT_COLUMNS = ["service_rate_pct", "t_wait_s", "t_total_s", "vmt_mi"]


def paper_tables() -> dict:
    """The paper's tables (``tables.json`` beside the data directory: ``../shared/paper``), or {}."""
    d = data_dir()
    tables = d.parent / "paper" / "tables.json" if d else None
    return json.loads(tables.read_text()) if tables and tables.exists() else {}


PAPER_NAMES = {"vmt_plus_d_hold_mi": "vmt_plus_d_hold"}  # our column -> the paper table's


def _paper_value(grid: dict, values: dict, column: str, paper: dict) -> Any:
    """The paper's value for a cell, when the grid maps onto one of its tables (``values``: every
    setting of the cell, :attr:`~starsplus.analysis.experiments.Cell.settings`, over the grid's
    ``[set]``)."""
    values = {**grid.get("set", {}), **values}
    service = "RPMP" if float(values.get("constraints.max_walk_m", 0)) > 0 else "RP"
    if grid.get("paper") == "rebalancing":
        names: dict[Any, str] = {"none": "None", "stars": "STaRS", "stars+": "STaRS+"}  # keyed by a grid value
        row = paper.get("rebalancing_manhattan", {}).get(service, {}).get(names.get(values.get("rebalance.strategy")))
        cols = paper.get("rebalancing_manhattan", {}).get("columns", [])
    elif grid.get("paper") == "strategies":
        names = {"stars+": "STaRS+", "ustars+": "USTaRS+", "wstars+": "WSTaRS+", "ilp": "ILP", "ilp-earlier": "ILP"}
        row = paper.get("strategies_manhattan", {}).get(service, {}).get(names.get(values.get("dispatch.strategy")))
        cols = paper.get("strategies_manhattan", {}).get("columns", [])
    elif grid.get("paper") == "nyc":
        table = paper.get("nyc_metro", {}).get(service, {})
        cols = table.get("columns", [])
        fleet = values.get("fleet.size")
        row = next((r for r in table.get("rows", []) if r and r[0] == fleet), None)
    else:
        return None
    column = PAPER_NAMES.get(column, column)
    if row is None or column not in cols:
        return None
    return row[cols.index(column)]


TIMING_COLUMNS = {"t_exe_s": "simulate_s", "t_iteration_s": "t_iteration_mean_s"}


def cell_values(cell: Path) -> dict:
    """A cell's metrics, plus its timings (``t_exe_s``: the simulation loop; ``t_iteration_s``: mean
    batch time), which live in ``run.json`` because they are not deterministic."""
    m = json.loads((cell / "metrics.json").read_text())
    timings = json.loads((cell / "run.json").read_text()).get("timings_s", {})
    m.update({col: timings[key] for col, key in TIMING_COLUMNS.items() if key in timings})
    return m


def region_table(requests: pd.DataFrame, where: np.ndarray, groups: dict[str, str] | None = None) -> pd.DataFrame:
    """:func:`~starsplus.rundir.metrics.metrics_by_region` of ``requests`` (origin regions ``where``),
    plus one row per group of regions (``groups``: region -> group name) before the total row."""
    from starsplus.rundir.metrics import metrics_by_region

    table = metrics_by_region(requests, where)
    if not groups:
        return table
    grouped = metrics_by_region(requests, np.array([groups.get(r, r) for r in where], dtype=object))
    extra = grouped[grouped["region"].isin(set(groups.values()))]
    return pd.concat([table.iloc[:-1], extra, table.iloc[-1:]], ignore_index=True)


def region_tables(grid: dict, cells: list[Cell], out: Path, regions: dict[str, list]) -> dict[str, pd.DataFrame]:
    """Each cell's :func:`region_table` by region of its requests' origins (``regions``: named
    polygons), with the grid's ``region_groups`` (e.g. ``{"Other boroughs" = ["Bronx", ...]}``, the
    paper's split) as extra rows; keyed by the cell's folder name."""
    from starsplus.rundir.metrics import region_of
    from starsplus.rundir.read import RunDir

    groups = {r: g for g, members in grid.get("region_groups", {}).items() for r in members}
    tables = {}
    for cell in cells:
        kept = out / "cells" / cell.key / "cityscale.json"  # the cell's summary (analysis.cityscale.city_summary)
        if kept.is_file():
            tables[cell.key] = pd.DataFrame(json.loads(kept.read_text())["regions"])
            continue
        run = RunDir(out / "cells" / cell.key)
        lon, lat = run.lonlat(run.requests["origin_node"].to_numpy(np.float64))
        tables[cell.key] = region_table(run.requests, region_of(lon, lat, regions), groups)
    return tables


def tabulate_regions(grid: dict, cells: list[Cell], out: Path, regions_file: Path,
                     region_field: str | None = None) -> str:
    """The cells' metrics by region of the requests' origins (e.g. Manhattan vs the other boroughs).

    Parameters
    ----------
    grid
        The grid (as read by :func:`load_grid`).
    cells
        Its cells, all finished.
    out
        The experiment's output folder (holding ``cells/<key>/``).
    regions_file
        The polygon file of the regions (GeoJSON, ``.shp`` or a zipped shapefile:
        :func:`starsplus.inputs.clip.read_named_polygons`).
    region_field
        The property naming the regions; default the grid's ``region_field``, else the first of
        ``name``, ``borough``, ``zone``, ``region``... every feature has.

    Returns
    -------
    str
        The Markdown table: a row per cell and region (the grid's ``region_groups`` and all
        requests included).
    """
    from starsplus.inputs.clip import read_named_polygons

    field = region_field or grid.get("region_field")
    tables = region_tables(grid, cells, out, read_named_polygons(regions_file, field))
    keys = list(grid["axes"])
    cols = ["n_requests", "service_rate_pct", "t_wait_s", "t_total_s", "w_pick_m", "w_drop_m"]
    head = [k.split(".")[-1] for k in keys] + ["region"] + cols
    lines = [f"# {grid['name']}: by region of origin ({regions_file.name})", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cell in cells:
        for row in tables[cell.key].to_dict("records"):
            vals = ["-" if row[c] is None or pd.isna(row[c]) else f"{row[c]:,.2f}" if isinstance(row[c], float)
                    else f"{row[c]:,}" for c in cols]
            region = str(row["region"]).replace("|", "/")  # a bar would end the Markdown cell
            lines.append("| " + " | ".join([*(str(cell.values[k]) for k in keys), region, *vals]) + " |")
    if grid.get("note"):
        lines += ["", str(grid["note"]).strip()]
    return "\n".join(lines) + "\n"


def _fmt(value: Any) -> str:
    return "-" if value is None or (isinstance(value, float) and np.isnan(value)) else f"{value:,.2f}"


def tabulate(grid: dict, cells: list[Cell], out: Path) -> str:
    """The experiment's Markdown table, one row per cell.

    The grid's ``columns`` (each with the paper's value beside it when the grid names a paper
    table), then a note on the demand of the first cell.

    Parameters
    ----------
    grid
        The grid (as read by :func:`load_grid`).
    cells
        Its cells (:func:`cells_of`), all finished.
    out
        The experiment's output folder (holding ``cells/<key>/``).

    Returns
    -------
    str
        The Markdown text.
    """
    columns = grid.get("columns", DEFAULT_COLUMNS)
    keys = list(grid["axes"])
    head = [k.split(".")[-1] for k in keys]
    rows = aggregate(table_rows(grid, cells, out), keys, columns)
    seeded = any(r["n_seeds"] > 1 for r in rows)
    if seeded:
        head.append("seeds")
    for c in columns:
        head += [c] + ([f"{c} (paper)"] if grid.get("paper") else [])
    lines = [f"# {grid['name']}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        row = [str(r[k]) for k in keys] + ([str(r["n_seeds"])] if seeded else [])
        for c in columns:
            text = _fmt(r[c])
            if r["n_seeds"] > 1 and r[c] is not None:
                text += f" [{_fmt(r[c + ' min'])}, {_fmt(r[c + ' max'])}]"
            row.append(text)
            if grid.get("paper"):
                row.append(_fmt(r[f"{c} (paper)"]))
        lines.append("| " + " | ".join(row) + " |")
    run0 = json.loads((out / "cells" / cells[0].key / "run.json").read_text())
    cleaning = run0["demand"]["cleaning"]
    scale = cleaning.get("scale_factor", 1.0)
    source = run0["config"]["demand"].get("path") or "synthetic demand"
    demand = f"{run0['demand']['requests']:,} requests from {Path(source).name}"
    composite = cleaning.get("composite")
    if composite:  # never mistaken for a real day
        parts = ", ".join(f"{k} {v:,}" for k, v in composite.get("parts", {}).items())
        demand = f"{run0['demand']['requests']:,} requests, a {composite['label']}; its parts: {parts}"
    if scale != 1.0:
        demand += f", scaled x{scale} from {cleaning.get('scaled_from', 0):,} by resampling"
    if seeded:
        lines += ["", "Each value: the mean over the seeds [least, largest]."]
    lines += ["", f"Demand (first cell): {demand}.",
              f"Run directories: `{out / 'cells'}` (each passed `starsplus audit` when it finished)."]
    if grid.get("note"):  # e.g. what the paper's values beside ours are of
        lines += ["", str(grid["note"]).strip()]
    return "\n".join(lines) + "\n"


def table_rows(grid: dict, cells: list[Cell], out: Path) -> list[dict[str, Any]]:
    """The values of the experiment's table, one mapping per cell, in the table's order.

    Parameters
    ----------
    grid
        The grid (as read by :func:`load_grid`).
    cells
        Its cells (:func:`cells_of`), all finished.
    out
        The experiment's output folder (holding ``cells/<key>/``).

    Returns
    -------
    list of dict
        ``cell`` (the cell's folder name), each axis by its dotted key (and ``seed`` in a grid with
        seeds), then each of the grid's ``columns`` followed, when the grid names a paper table,
        by ``"<column> (paper)"``; None where a value is missing.
    """
    paper = paper_tables()
    columns = grid.get("columns", DEFAULT_COLUMNS)
    rows = []
    for cell in cells:
        m = cell_values(out / "cells" / cell.key)
        row: dict[str, Any] = {"cell": cell.key, **{k: cell.values[k] for k in grid["axes"]}}
        if SEED_AXIS in cell.values:
            row[SEED_AXIS] = cell.values[SEED_AXIS]
        for c in columns:
            row[c] = m.get(c)
            if grid.get("paper"):
                row[f"{c} (paper)"] = _paper_value(grid, {**cell.values, **cell.settings}, c, paper)
        rows.append(row)
    return rows


def aggregate(rows: list[dict[str, Any]], keys: list[str], columns: list[str]) -> list[dict[str, Any]]:
    """The rows of :func:`table_rows` folded over their seeds: one row per combination of ``keys``.

    Parameters
    ----------
    rows
        One per cell (:func:`table_rows`).
    keys
        The axes that tell cells apart, but the seed.
    columns
        The metric columns.

    Returns
    -------
    list of dict
        In the order of the combinations' first cells: the axis values, ``n_seeds``, ``seeds``,
        ``cells`` (the folder names), and per column its mean over the seeds, ``"<column> min"``
        and ``"<column> max"`` (None where no seed has a value) and the paper's value when the
        rows carry it.
    """
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for combo, members in groups.items():
        row: dict[str, Any] = dict(zip(keys, combo))
        row["n_seeds"] = len(members)
        row["seeds"] = [m.get(SEED_AXIS) for m in members]
        row["cells"] = [m["cell"] for m in members]
        for c in columns:
            vals = [float(m[c]) for m in members if m.get(c) is not None]
            row[c] = float(np.mean(vals)) if vals else None
            row[f"{c} min"] = min(vals) if vals else None
            row[f"{c} max"] = max(vals) if vals else None
            if f"{c} (paper)" in members[0]:
                row[f"{c} (paper)"] = members[0][f"{c} (paper)"]
        out.append(row)
    return out
