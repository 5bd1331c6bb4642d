"""The city-scale case study's outputs of an experiment, asked for by grid keys.

* ``fleet_use = true``: how the fleet was used (``<name>_fleet_use.md`` and
  ``<name>_served_by_hour.png``): per cell, the vehicles that never served a request (the
  paper's vehicles start at random intersections of the whole city and its rebalancer moves only
  a vehicle that *gets* idle, so one that starts out of reach of every request may never move),
  and the share of requests served by hour of the day.
* ``borough_table = true`` (with ``regions``): the demand's requests by region of origin beside
  the paper's table "Distribution of requests in boroughs of NYC" (``<name>_boroughs.md``).
* ``split_figures = [metric, ...]`` (with ``regions`` and ``region_groups``): the paper's
  figures of Manhattan against the five boroughs (a) and of Manhattan against the other boroughs
  combined (b), one PNG per metric (``<name>_split_<metric>.png``), each metric against the last
  axis (the fleet size), one line per value of the variation axis (capacity, D_w, ...). The axis
  ``variant`` tells the Manhattan-scale cells (``"manhattan"``: Manhattan's network and
  demand alone) from the city-scale ones (``"city"``).

Everything here reads finished cells: run directories, or the summary :func:`city_summary` keeps
of one (``cityscale.json``: :mod:`starsplus.analysis.paper.keep`) where only that is left.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from starsplus.analysis.grid import SEED_AXIS, Cell
from starsplus.config import PAPER_BOROUGH_COUNTS
from starsplus.diskcache import write_atomic

_BLOCKS = [(0, 4), (4, 8), (8, 12), (12, 16), (16, 20), (20, 24)]
#: a cell's city-scale summary, kept in place of its run directory's tables
KEPT = "cityscale.json"


def _kept(cell: Path, part: str) -> Any:
    """One part of a cell's kept summary (:func:`city_summary`), or None where the cell has none."""
    import json

    f = cell / KEPT
    return json.loads(f.read_text()).get(part) if f.is_file() else None


def city_summary(grid: dict, cell: Path, regions: dict[str, list] | None) -> dict[str, Any]:
    """What this module reads of a run directory, for a grid: its :func:`fleet_use` and, with the
    grid's ``regions`` (named polygons), its requests by region of origin and its
    :func:`~starsplus.analysis.tables.region_table` (records)."""
    from starsplus.analysis.tables import region_tables

    out: dict[str, Any] = {"fleet_use": fleet_use(cell)}
    if regions is not None:
        names, counts = np.unique(_origins(cell, regions).astype(str), return_counts=True)
        out["origins"] = dict(zip(names.tolist(), counts.tolist()))
        one = Cell(key=cell.name, overrides=[], values={})
        out["regions"] = region_tables(grid, [one], cell.parent.parent, regions)[cell.name].to_dict("records")
    return out


@dataclass
class Part:
    """One output: a table (``head``, ``rows`` of text, written to ``file``) or a ``figure``."""

    title: str
    file: str = ""  #: the Markdown file's name, for a table
    head: list[str] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    note: str = ""
    figure: Path | None = None

    def markdown(self) -> str:
        """The table as Markdown."""
        lines = [f"# {self.title}", "", "| " + " | ".join(self.head) + " |", "|" + "---|" * len(self.head)]
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(lines + (["", self.note] if self.note else [])) + "\n"

    def write(self, path: Path) -> None:
        """Write :meth:`markdown` to ``path``."""
        path.write_text(self.markdown())


def _axis_text(grid: dict, cell: Cell) -> list[str]:
    keys = [*grid["axes"], *([SEED_AXIS] if SEED_AXIS in cell.values else [])]
    return [str(cell.values[k]) for k in keys]


def _head(grid: dict, cells: list[Cell]) -> list[str]:
    keys = [*grid["axes"], *([SEED_AXIS] if cells and SEED_AXIS in cells[0].values else [])]
    return [k.split(".")[-1] for k in keys]


def fleet_use(cell: Path) -> dict[str, Any]:
    """How a run used its fleet.

    Parameters
    ----------
    cell : Path
        A run directory.

    Returns
    -------
    dict
        ``vehicles``; ``never_used_pct``: vehicles that served no request (%);
        ``never_moved_pct``: vehicles that drove no metre (%); ``served_by_hour_pct``: 24 values,
        the requests served among those of each hour of the day (request time), None for an hour
        without requests; ``served_by_block_pct``: the same over the 4-hour blocks of
        :data:`_BLOCKS`; ``service_rate_pct``.
    """
    kept = _kept(cell, "fleet_use")
    if kept is not None:
        return dict(kept)
    vehicles = pd.read_parquet(cell / "vehicles.parquet", columns=["served_requests", "distance_m"])
    req = pd.read_parquet(cell / "requests.parquet", columns=["request_time", "status"])
    hour = np.clip((req["request_time"].to_numpy() // 3600).astype(np.int64), 0, 23)
    served = (req["status"] == "served").to_numpy()
    n = np.bincount(hour, minlength=24)
    s = np.bincount(hour, weights=served, minlength=24)
    by_hour = [None if n[h] == 0 else 100.0 * s[h] / n[h] for h in range(24)]
    by_block = [None if n[a:b].sum() == 0 else 100.0 * s[a:b].sum() / n[a:b].sum() for a, b in _BLOCKS]
    return {"vehicles": len(vehicles), "served_by_block_pct": by_block,
            "never_used_pct": 100.0 * float((vehicles["served_requests"] == 0).mean()),
            "never_moved_pct": 100.0 * float((vehicles["distance_m"] == 0).mean()),
            "served_by_hour_pct": by_hour, "service_rate_pct": 100.0 * float(served.mean()) if len(served) else None}


def fleet_use_part(grid: dict, cells: list[Cell], out: Path) -> tuple[Part, dict[str, dict]]:
    """The table of :func:`fleet_use` per cell (served share in 4-hour blocks), and the values."""
    uses = {c.key: fleet_use(out / "cells" / c.key) for c in cells}
    blocks = [f"{a:02d}-{b:02d} h %" for a, b in _BLOCKS]
    head = [*_head(grid, cells), "vehicles", "never used %", "never moved %", "service %", *blocks]
    rows = []
    for c in cells:
        u = uses[c.key]
        rows.append([*_axis_text(grid, c), f"{u['vehicles']:,}", f"{u['never_used_pct']:.1f}",
                     f"{u['never_moved_pct']:.1f}", f"{u['service_rate_pct']:.2f}",
                     *("-" if v is None else f"{v:.1f}" for v in u["served_by_block_pct"])])
    note = ("never used: served no request all day; never moved: drove no metre (it started where no request "
            "reached it, and the rebalancer moves only a vehicle that gets idle).")
    return Part(f"{grid['name']}: fleet use and service by hour of the day", f"{grid['name']}_fleet_use.md",
                head, rows, note), uses


def plot_served_by_hour(grid: dict, cells: list[Cell], uses: dict[str, dict], out: Path) -> Path:
    """``<name>_served_by_hour.png``: the share of requests served by hour of the day, a line per cell
    (the first seed of each)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    seen = set()
    for c in cells:
        label = ", ".join(f"{k.split('.')[-1]}={c.values[k]}" for k in grid["axes"])
        if label in seen:
            continue
        seen.add(label)
        y = [np.nan if v is None else v for v in uses[c.key]["served_by_hour_pct"]]
        ax.plot(np.arange(24) + 0.5, y, marker=".", label=label)
    ax.set_xlabel("hour of the day (request time)")
    ax.set_ylabel("requests served (%)")
    ax.set_xlim(0, 24)
    ax.set_title(f"{grid['name']}: service by hour")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    path = out / f"{grid['name']}_served_by_hour.png"
    write_atomic(path, fig.savefig)
    plt.close(fig)
    return path


def _origins(cell: Path, regions: dict[str, list]) -> np.ndarray:
    from starsplus.rundir.metrics import region_of
    from starsplus.rundir.read import RunDir

    run = RunDir(cell)
    lon, lat = run.lonlat(run.requests["origin_node"].to_numpy(np.float64))
    return region_of(lon, lat, regions)


def boroughs_part(grid: dict, cells: list[Cell], out: Path, regions: dict[str, list]) -> Part:
    """The first cell's requests by region of origin beside the paper's borough table."""
    first = out / "cells" / cells[0].key
    ours = _kept(first, "origins")
    if ours is None:
        names, counts = np.unique(_origins(first, regions).astype(str), return_counts=True)
        ours = dict(zip(names.tolist(), counts.tolist()))
    n, n_paper = sum(ours.values()), sum(PAPER_BOROUGH_COUNTS.values())
    rows = []
    for b in [*PAPER_BOROUGH_COUNTS, *sorted(set(ours) - set(PAPER_BOROUGH_COUNTS))]:
        k, p = ours.get(b, 0), PAPER_BOROUGH_COUNTS.get(b)
        rows.append([b, f"{k:,}", f"{100.0 * k / n:.2f}", "-" if p is None else f"{p:,}",
                     "-" if p is None else f"{100.0 * p / n_paper:.2f}"])
    rows.append(["all", f"{n:,}", "100", f"{n_paper:,}", "100"])
    note = (f"Ours: the requests of cell {cells[0].key}, by the borough polygon their origin node lies in; its demand "
            "is a composite day (composed from real pieces, not a real day). The paper's: TLC yellow and green taxis "
            "of 2015-09-07.")
    return Part(f"{grid['name']}: requests by borough of origin", f"{grid['name']}_boroughs.md",
                ["borough", "requests", "%", "paper: requests", "paper: %"], rows, note)


def split_rows(grid: dict, cells: list[Cell], out: Path, regions: dict[str, list]) -> list[dict[str, Any]]:
    """Per cell and region (each region, each group of ``region_groups``, and all), its metrics by
    region of origin (:func:`~starsplus.analysis.tables.region_tables`) with the cell's axis values."""
    from starsplus.analysis.tables import region_tables

    tables = region_tables(grid, cells, out, regions)
    return [{**c.values, **r} for c in cells for r in tables[c.key].to_dict("records")]


def plot_split(grid: dict, rows: list[dict[str, Any]], out: Path, metric: str) -> Path:
    """``<name>_split_<metric>.png``: (a) Manhattan-scale against city-scale, all requests; (b) the
    city-scale cells' Manhattan requests against the other boroughs combined; the metric against
    the last axis, one line per value of the variation axis, averaged over seeds."""
    import matplotlib.pyplot as plt

    from starsplus.rundir.metrics import ALL

    keys = list(grid["axes"])
    x_key = keys[-1]
    var_keys = [k for k in keys[:-1] if k != "variant"]
    other = next(iter(grid.get("region_groups", {})), "Other boroughs")
    frame = pd.DataFrame(rows)
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11.0, 4.2), dpi=110, sharey=True)
    panels = ((ax_a, (("manhattan", ALL, "Manhattan"), ("city", ALL, "NYC")), "(a) Manhattan against NYC 5 boroughs"),
              (ax_b, (("city", "Manhattan", "Manhattan"), ("city", other, other)),
               f"(b) Manhattan against {other.lower()} combined"))
    for ax, lines, title in panels:
        for variant, region, name in lines:
            part = frame[(frame["variant"] == variant) & (frame["region"] == region)] if "variant" in frame \
                else frame[frame["region"] == region]
            if part.empty:
                continue
            for i, (combo, sub) in enumerate(part.groupby(var_keys, sort=True) if var_keys else [((), part)]):
                combo = combo if isinstance(combo, tuple) else (combo,)
                mean = sub.groupby(x_key)[metric].mean()
                label = name + "".join(f", {k.split('.')[-1]}={v}" for k, v in zip(var_keys, combo))
                # a colour per value of the variation, Manhattan solid and the other line dashed
                ax.plot(mean.index, mean.to_numpy(dtype=float), marker="o", color=f"C{i}",
                        linestyle="-" if name == "Manhattan" else "--", label=label)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(x_key)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    ax_a.set_ylabel(metric)
    fig.suptitle(f"{grid['name']}: {metric}", fontsize=10)
    fig.tight_layout()
    path = out / f"{grid['name']}_split_{metric}.png"
    write_atomic(path, fig.savefig)
    plt.close(fig)
    return path


def cityscale_parts(grid: dict, cells: list[Cell], out: Path, regions_file: Path | None) -> list[Part]:
    """Every output the grid asks for (see the module docstring), its figures drawn into ``out``."""
    parts: list[Part] = []
    if not cells:
        return parts
    if grid.get("fleet_use"):
        part, uses = fleet_use_part(grid, cells, out)
        parts += [part, Part("service by hour of the day", figure=plot_served_by_hour(grid, cells, uses, out))]
    if regions_file is None or not (grid.get("borough_table") or grid.get("split_figures")):
        return parts
    from starsplus.inputs.clip import read_named_polygons

    regions = read_named_polygons(regions_file, grid.get("region_field"))
    if grid.get("borough_table"):
        parts.append(boroughs_part(grid, cells, out, regions))
    if grid.get("split_figures"):
        rows = split_rows(grid, cells, out, regions)
        parts += [Part(f"{m}: Manhattan against NYC and against the other boroughs combined",
                       figure=plot_split(grid, rows, out, m)) for m in grid["split_figures"]]
    return parts


def write_cityscale(grid: dict, cells: list[Cell], out: Path, regions_file: Path | None) -> list[Path]:
    """Write :func:`cityscale_parts`' tables as Markdown beside the experiment's table; returns every file."""
    written: list[Path] = []
    for part in cityscale_parts(grid, cells, out, regions_file):
        if part.figure is not None:
            written.append(part.figure)
            continue
        path = out / part.file
        write_atomic(path, part.write)
        written.append(path)
    return written
