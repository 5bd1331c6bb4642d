"""The sections of the paper report, each from the finished cells of one member of the suite.

Every function takes a :class:`Member` (a grid, its finished cells and their rows folded over the
seeds) and returns report blocks (:mod:`starsplus.analysis.paper.blocks`) and what the JSON twin
holds of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from starsplus.analysis.grid import Cell
from starsplus.analysis.paper import blocks as B
from starsplus.analysis.paper.readings import by_reading, reading_label

#: the paper's name of each of our strategies and rebalancers (rows of its tables)
STRATEGY_NAMES = {"stars+": "STaRS+", "ustars+": "USTaRS+", "wstars+": "WSTaRS+", "ilp": "ILP"}
REBALANCER_NAMES = {"none": "None", "stars": "STaRS", "stars+": "STaRS+", "lp": "LP"}
#: (column, heading, digits) of the paper's tables, in its order
COLUMNS = [("service_rate_pct", "service %", 2), ("t_wait_s", "t_wait s", 1), ("t_total_s", "t_total s", 1),
           ("t_extra_s", "t_extra s", 1), ("w_pick_m", "w_pick m", 1), ("w_drop_m", "w_drop m", 1),
           ("w_total_m", "w_total m", 1), ("vmt_mi", "VMT mi", 2), ("vmt_plus_d_hold_mi", "VMT + d_hold mi", 2),
           ("vmt_rebalance_mi", "rebalancing mi", 2), ("t_iteration_s", "t_iteration s", 3), ("t_exe_s", "t_exe s", 0),
           ("bph", "BPH", 2), ("occ", "occ", 2)]
WALK_COLUMNS = ("w_pick_m", "w_drop_m", "w_total_m")


@dataclass
class Member:
    """A grid of the suite with its finished cells: ``rows`` per cell (:func:`~starsplus.analysis.tables.table_rows`),
    ``folded`` over the seeds (:func:`~starsplus.analysis.tables.aggregate`) by the grid's axes."""

    name: str
    grid: dict
    base: Path  #: the grid's base scenario file
    out: Path
    cells: list[Cell]
    rows: list[dict[str, Any]]
    folded: list[dict[str, Any]]


def fmt(value: Any, digits: int = 2) -> str:
    """A number as the report writes it (``-`` for none)."""
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return "-"
    return f"{value:,.{digits}f}"


def ours(row: dict[str, Any], col: str, digits: int) -> str:
    """The seeds' mean, with their range when there are several: ``61.00 (60.52-61.41)``."""
    mean = row.get(col)
    if mean is None:
        return "-"
    text = fmt(mean, digits)
    if row.get("n_seeds", 1) > 1 and row.get(f"{col} min") is not None:
        text += f" ({fmt(row[f'{col} min'], digits)}-{fmt(row[f'{col} max'], digits)})"
    return text


def mode_of(row: dict[str, Any]) -> str:
    """RP, or RPMP with its walking limit."""
    walk = float(row.get("constraints.max_walk_m") or 0)
    return "RP" if walk == 0 else f"RPMP (D_w = {walk:g} m)"


def paper_table(rows: list[dict[str, Any]], label_key: str, names: dict[str, str],
                columns: list[tuple[str, str, int]]) -> list[B.Block]:
    """One table per mode: for each row ours (mean and range), the paper's value and the difference."""
    out: list[B.Block] = []
    for mode in dict.fromkeys(mode_of(r) for r in rows):
        part = [r for r in rows if mode_of(r) == mode]
        cols = [c for c in columns if mode != "RP" or c[0] not in WALK_COLUMNS]
        cols = [c for c in cols if any(r.get(c[0]) is not None for r in part)]
        body = []
        for r in part:
            name = names.get(str(r[label_key]), str(r[label_key]))
            body.append([f"**{name}**", f"ours ({r['n_seeds']} seed{'s' if r['n_seeds'] > 1 else ''})",
                         *(ours(r, c, d) for c, _, d in cols)])
            if any(r.get(f"{c} (paper)") is not None for c, _, _ in cols):
                body.append(["", "paper", *(fmt(r.get(f"{c} (paper)"), d) for c, _, d in cols)])
                body.append(["", "difference", *(
                    fmt(r[c] - r[f"{c} (paper)"], d) if r.get(c) is not None and r.get(f"{c} (paper)") is not None
                    else "-" for c, _, d in cols)])
        out += [B.h(mode, 3), B.table(["", "", *(h for _, h, _ in cols)], body)]
    return out


def provenance(members: list[Member]) -> dict[str, Any]:
    """The commits, machines and seeds of every finished cell (from their ``run.json``)."""
    import json

    commits: dict[str, int] = {}
    machines: dict[str, int] = {}
    seeds: set[int] = set()
    for m in members:
        for c in m.cells:
            info = json.loads((m.out / "cells" / c.key / "run.json").read_text())
            src = info.get("source") or {}
            key = (src.get("commit") or "unknown")[:10] + (" (local changes)" if src.get("dirty") else "")
            commits[key] = commits.get(key, 0) + 1
            mach = info.get("machine") or {}
            name = f"{mach.get('cpu', 'not recorded')}, {mach.get('cores', '?')} cores" if mach else "not recorded"
            machines[name] = machines.get(name, 0) + 1
            seeds.add(int(info["config"]["seed"]))
    return {"commits": commits, "machines": machines, "seeds": sorted(seeds)}


def readings_section(m: Member, defaults: dict[str, Any]) -> tuple[list[B.Block], dict[str, Any]]:
    """A readings grid: the distance of each reading from the paper's table, the closest marked."""
    key = m.grid["reading"]
    columns = m.grid.get("columns", [])
    table = by_reading(m.folded, key, columns, m.rows, tuple(str(v) for v in m.grid.get("not_readings", [])))
    default = reading_label(defaults, key)
    head = ["reading", "cells", "distance", "per seed", "service MAE (points)", "delay MAE (s)", "farthest value", ""]
    body = []
    for t in table:
        worst = t["worst"]
        far = "-" if worst is None else f"{worst['column']} of {', '.join(f'{v}' for v in worst['cell'].values())}"
        mark = " ".join(x for x in ("**closest**" if t.get("best") else "",
                                     "" if t["reading_of_the_paper"] else "(ours, not a reading of the paper)",
                                     "(default)" if t["reading"] == default else "") if x)
        per = ", ".join(fmt(d, 3) for d in (t.get("per_seed") or {}).values())
        body.append([f"`{t['reading']}`", str(t["rows"]), fmt(t["distance"], 3), per, fmt(t["service_mae_pts"], 2),
                     fmt(t["delay_mae_s"], 1), far, mark])
    text = str(m.grid.get("description") or "").strip()
    names = key if isinstance(key, str) else " / ".join(key)
    out = [B.h(f"{m.name}: `{names}`", 3)] + ([B.p(text)] if text else []) + [B.table(head, body)]
    compact = [c for c in COLUMNS if c[0] in columns and c[0] in
               ("service_rate_pct", "t_wait_s", "t_total_s", "t_extra_s", "w_total_m", "vmt_mi", "vmt_rebalance_mi")]
    keys = [k for k in m.grid["axes"]]
    detail = []
    for r in m.folded:
        detail.append([*(str(r[k]) for k in keys),
                       *(f"{ours(r, c, d)} / {fmt(r.get(f'{c} (paper)'), d)}" for c, _, d in compact)])
    out += [B.p("Every cell, ours (mean and range over the seeds) / the paper's:"),
            B.table([k.split(".")[-1] for k in keys] + [h for _, h, _ in compact], detail)]
    return out, {"reading": key, "default": default, "distances": table}


def stranding_of(cell: Path) -> dict[str, Any]:
    """How much of one finished cell's fleet is stranded: vehicles that never pick anyone up, whose
    last pickup is before 06:00, and that pick up after 20:00, and the service before and after
    06:00 (from ``requests.parquet``, or the cell's ``stranding.json`` where only its summary is
    kept: ``benchmarks/paper_suite.py``)."""
    import json

    kept = cell / "stranding.json"
    if kept.is_file():
        return dict(json.loads(kept.read_text()))
    req = pd.read_parquet(cell / "requests.parquet", columns=["request_time", "status", "vehicle_id", "pickup_time"])
    fleet = int(json.loads((cell / "run.json").read_text())["config"]["fleet"]["size"])
    served = req[req["status"] == "served"]
    last = served.groupby("vehicle_id")["pickup_time"].max()
    late = served.loc[served["pickup_time"] >= 20 * 3600, "vehicle_id"].nunique()
    day = req["request_time"] >= 6 * 3600
    return {"never_pick_up": fleet - last.size, "last_pickup_before_6h": int((last < 6 * 3600).sum()),
            "pick_up_after_20h": int(late),
            "service_before_6h_pct": 100.0 * float((req.loc[~day, "status"] == "served").mean()) if (~day).any()
            else None,
            "service_after_6h_pct": 100.0 * float((req.loc[day, "status"] == "served").mean()) if day.any()
            else None}


def stranding(m: Member) -> pd.DataFrame:
    """Per finished cell: how much of the fleet is stranded (:func:`stranding_of`)."""
    rows = [{**{k: v for k, v in c.values.items() if k != "seed"}, "seed": c.values.get("seed"),
             **stranding_of(m.out / "cells" / c.key)} for c in m.cells]
    out = pd.DataFrame(rows)
    for col in () if out.empty else ("service_before_6h_pct", "service_after_6h_pct"):  # None: no request there
        out[col] = pd.to_numeric(out[col], errors="coerce")
    return out


def ilp_section(strategies: Member | None, swapped: Member) -> tuple[list[B.Block], dict[str, Any]]:
    """The ILP beside the heuristics, each with either rebalancer, and the ILP's gain over WSTaRS+
    split into what the rebalancer and what the assignment explain (RP and RPMP)."""
    cells: dict[tuple[str, str, str], dict[str, Any]] = {}  # (mode, strategy, rebalancer) -> folded row
    for r in strategies.folded if strategies else []:
        strategy = str(r["dispatch.strategy"])
        cells[(mode_of(r), strategy, "lp" if strategy == "ilp" else "stars+")] = r
    for row in swapped.folded:
        strategy, rebalancer = str(row["variant"]).split("/")
        cells[(mode_of(row), strategy, rebalancer)] = row
    cols = [("service_rate_pct", "service %", 2), ("t_wait_s", "t_wait s", 1), ("t_total_s", "t_total s", 1),
            ("vmt_mi", "VMT mi", 2), ("vmt_rebalance_mi", "rebalancing mi", 2)]
    out: list[B.Block] = []
    data: dict[str, Any] = {}
    for mode in dict.fromkeys(k[0] for k in cells):
        body = []
        for strategy in ("stars+", "ustars+", "wstars+", "ilp"):
            for rebalancer in ("stars+", "lp"):
                got = cells.get((mode, strategy, rebalancer))
                if got is None:
                    continue
                r = got
                own = rebalancer == ("lp" if strategy == "ilp" else "stars+")
                body.append([f"**{STRATEGY_NAMES[strategy]}**", REBALANCER_NAMES[rebalancer] + (" (its own)" if own else ""),
                             *(ours(r, c, d) for c, _, d in cols),
                             fmt(r.get("service_rate_pct (paper)"), 2) if own else "-"])
        out += [B.h(mode, 3), B.table(["strategy", "rebalancer", *(h for _, h, _ in cols), "paper service %"], body)]

        def service(strategy: str, rebalancer: str, mode: str = mode) -> float | None:
            r = cells.get((mode, strategy, rebalancer))
            return None if r is None else r.get("service_rate_pct")

        w_s, w_lp, i_lp, i_s = (service("wstars+", "stars+"), service("wstars+", "lp"), service("ilp", "lp"),
                                service("ilp", "stars+"))
        paper_w = (cells.get((mode, "wstars+", "stars+")) or {}).get("service_rate_pct (paper)")
        paper_i = (cells.get((mode, "ilp", "lp")) or {}).get("service_rate_pct (paper)")
        parts = {"paper_gain_pts": None if paper_w is None or paper_i is None else paper_i - paper_w,
                 "our_gain_pts": None if w_s is None or i_lp is None else i_lp - w_s,
                 "lp_rebalancer_on_wstars_pts": None if w_s is None or w_lp is None else w_lp - w_s,
                 "ilp_assignment_with_lp_pts": None if w_lp is None or i_lp is None else i_lp - w_lp,
                 "ilp_assignment_with_stars_pts": None if w_s is None or i_s is None else i_s - w_s,
                 "lp_rebalancer_on_ilp_pts": None if i_s is None or i_lp is None else i_lp - i_s}
        data[mode] = parts
        out.append(B.bullets([
            (f"The ILP's gain over WSTaRS+, each with its own rebalancer: paper {fmt(parts['paper_gain_pts'])} points, "
             f"ours {fmt(parts['our_gain_pts'])}."),
            (f"The LP rebalancer instead of STaRS+'s: WSTaRS+ {fmt(parts['lp_rebalancer_on_wstars_pts'])} points, the ILP "
             f"{fmt(parts['lp_rebalancer_on_ilp_pts'])}."),
            (f"The ILP's assignment instead of WSTaRS+'s: with the LP rebalancer {fmt(parts['ilp_assignment_with_lp_pts'])} "
             f"points, with STaRS+'s {fmt(parts['ilp_assignment_with_stars_pts'])}.")]))
    return out, data
