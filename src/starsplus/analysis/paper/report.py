"""The paper report: every table of the paper's Manhattan experiments, ours beside the paper's.

:func:`write_paper_report` reads the finished cells of a suite's members (``starsplus experiment
paper``) and writes ``paper.md``, ``paper.html`` (one page, figures embedded) and ``paper.json``
(the same numbers, machine-readable) into the suite's folder, with the figures as PNGs in
``paper_files/``. Each member's grid says which section it makes (``section``): ``strategies`` and
``rebalancing`` (the paper's two tables), ``readings`` (a grid with ``reading``: which reading of
the paper's text is closest to its tables), ``ilp`` (the ILP's gain and its rebalancer),
``ablation`` and ``stranding`` (the fleet without rebalancing); any other member is tabulated as
it is. The report ends with every remaining difference over the bars (2 points of service, 15 s
of delay), each with its measured cause or "unexplained", and the list of every table and figure
of the paper with its status here (``items.toml``).
"""

from __future__ import annotations

import datetime as _dt
import json
from importlib.resources import files
from pathlib import Path
from typing import Any

from starsplus.analysis.paper import blocks as B
from starsplus.analysis.paper.figures import against, beside
from starsplus.analysis.paper.sections import (
    COLUMNS,
    REBALANCER_NAMES,
    STRATEGY_NAMES,
    WALK_COLUMNS,
    Member,
    fmt,
    ilp_section,
    mode_of,
    ours,
    paper_table,
    provenance,
    readings_section,
    stranding,
)
from starsplus.analysis.tables import aggregate, paper_tables, table_rows
from starsplus.config import read_toml
from starsplus.diskcache import write_atomic
from starsplus.errors import StarsError

#: a difference from the paper above these is a gap the report lists: points of service, seconds of delay
GAP_SERVICE_PTS = 2.0
GAP_DELAY_S = 15.0


def items() -> dict[str, list[dict[str, Any]]]:
    """``items.toml``: the paper's tables and figures (``item``) and the measured causes of gaps (``gap``)."""
    data = read_toml(Path(str(files("starsplus.analysis.paper").joinpath("items.toml"))))
    return {"item": data.get("item", []), "gap": data.get("gap", [])}


def _flat(d: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def load_members(suite: dict, folder: Path, out: Path, only: list[str] | None) -> list[Member]:
    """The suite's members with their finished cells."""
    from starsplus.analysis.grid import _suite_member, grid_cells, load_grid
    from starsplus.config import scenario_file

    members = []
    for ref in suite["suite"]:
        grid, grid_folder = load_grid(_suite_member(ref, folder))
        mout = out / grid["name"]
        cells = [c for c in grid_cells(grid, only, True, grid["name"]) if (mout / "cells" / c.key / "metrics.json").exists()]
        rows = table_rows(grid, cells, mout) if cells else []
        folded = aggregate(rows, list(grid["axes"]), grid.get("columns", [])) if rows else []
        members.append(Member(grid["name"], grid, scenario_file(grid["base"], base=grid_folder), mout, cells, rows,
                              folded))
    return members


def _mode(r: dict[str, Any]) -> str:
    """A row's mode as the paper's tables name it: RP or RPMP."""
    return "RP" if mode_of(r) == "RP" else "RPMP"


def _gaps(m: Member, table: str, label: str, names: dict[str, str], notes: list[dict]) -> list[dict[str, Any]]:
    """The differences of a paper table's member over the bars, each with its note from ``items.toml``."""
    out = []
    for r in m.folded:
        row = names.get(str(r[label]), str(r[label]))
        for col in ("service_rate_pct", "t_wait_s", "t_total_s", "t_extra_s"):
            o, pv = r.get(col), r.get(f"{col} (paper)")
            if o is None or pv is None:
                continue
            bar = GAP_SERVICE_PTS if col == "service_rate_pct" else GAP_DELAY_S
            if abs(o - pv) <= bar:
                continue
            mode = _mode(r)
            note = next((n for n in notes if n.get("table") == table and n.get("mode") == mode
                         and n.get("row") == row and col in n.get("columns", [n.get("column")])), None)
            out.append({"table": table, "mode": mode, "row": row, "column": col, "ours": o, "paper": pv,
                        "difference": o - pv, "cause": note["cause"] if note else None,
                        "explained": note.get("explained", "yes") if note else "no",
                        "evidence": note.get("evidence") if note else None})
    return out


#: section -> (table name, the axis naming its rows, their names, heading, columns shown, columns drawn)
PAPER_TABLES: dict[str, tuple[str, str, dict[str, str], str, set[str], tuple[tuple[str, str], ...]]] = {
    "strategies": ("strategies", "dispatch.strategy", STRATEGY_NAMES,
                   "The strategy table (the paper's Table 'Comparing STaRS+ and ILP-method')",
                   {c[0] for c in COLUMNS} - {"vmt_rebalance_mi"},
                   (("service_rate_pct", "service rate (%)"), ("t_total_s", "total delay t_total (s)"))),
    "rebalancing": ("rebalancing", "rebalance.strategy", REBALANCER_NAMES,
                    "The rebalancing table (the paper's Table 'rebalancing')",
                    {"service_rate_pct", "vmt_mi", "vmt_rebalance_mi", "t_wait_s", "t_total_s", "bph", "occ"},
                    (("service_rate_pct", "service rate (%)"), ("vmt_mi", "VMT per vehicle (mi)"))),
}


#: every section a suite member may name (its grid's ``section``): the report's parts
SECTIONS = frozenset({*PAPER_TABLES, "readings", "stranding", "ilp", "ablation", "cityscale"})


def _missing_rows(m: Member, table: str, label: str, names: dict[str, str]) -> dict[str, list[str]]:
    """The paper's rows of ``table`` (per mode) that no finished cell of ``m`` gives."""
    paper = paper_tables().get(f"{table}_manhattan", {})
    ours: dict[str, set[str]] = {}
    for r in m.folded:
        ours.setdefault(_mode(r), set()).add(names.get(str(r[label]), str(r[label])))
    out = {}
    for mode in ("RP", "RPMP"):
        rows = [name for name in paper.get(mode, {}) if name not in ours.get(mode, set())]
        if rows:
            out[mode] = rows
    return out


def _missing_fleets(m: Member) -> dict[str, list[str]]:
    """The fleet sizes of the paper's NYC tables (per mode) that no finished cell of ``m`` gives."""
    paper = paper_tables().get("nyc_metro", {})
    out = {}
    for mode in ("RP", "RPMP"):
        ours = {int(r["fleet.size"]) for r in m.folded if _mode(r) == mode}
        rows = [f"{int(row[0]):,} vehicles" for row in paper.get(mode, {}).get("rows", []) if int(row[0]) not in ours]
        if rows:
            out[mode] = rows
    return out


def _section(m: Member) -> str:
    sec = str(m.grid.get("section", ""))
    if sec not in SECTIONS:
        raise StarsError(f"grid {m.name}: section = {sec!r}; a paper report's member names one of "
                         f"{', '.join(sorted(SECTIONS))}", source=m.name)
    return sec


def write_paper_report(suite: dict, folder: Path, out: Path, only: list[str] | None = None) -> Path:
    """Write ``paper.md``, ``paper.html`` and ``paper.json`` of a suite's finished cells; returns the Markdown's path.

    Parameters
    ----------
    suite
        The suite (``paper.toml``: ``suite = [...]``, ``description``).
    folder
        The suite file's folder (its members' paths are relative to it).
    out
        The suite's output folder (each member in ``out/<grid name>``).
    only
        The slice that was run (``--only``).
    """
    from starsplus.analysis.report.html import CSS
    from starsplus.config import load_config
    from starsplus.sim.pipeline import machine, source_revision

    members = load_members(suite, folder, out, only)
    by_section: dict[str, Member] = {}
    for m in members:  # the first member of each section (the ILP's window comes after the day), and by name
        by_section.setdefault(_section(m), m)
        by_section.setdefault(m.name, m)
    meta = items()
    src = source_revision() or {}
    prov = provenance(members)
    made = {"commit": src.get("commit"), "dirty": src.get("dirty"), "machine": machine(),
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), **prov}
    figs = out / f"{suite['name']}_files"
    figs.mkdir(parents=True, exist_ok=True)
    doc: list[B.Block] = [B.h(f"{suite['name']}: the paper's tables, ours beside the paper's", 1),
                          B.p(str(suite.get("description", "")).strip()),
                          B.p(f"Made by `starsplus experiment {suite['name']}` at commit `{(made['commit'] or '?')[:10]}`"
                              f"{' with local changes' if made['dirty'] else ''} on {made['date']}. Cells by commit: "
                              + ", ".join(f"`{k}` {v}" for k, v in prov["commits"].items())
                              + "; by machine: " + ", ".join(f"{k} ({v})" for k, v in prov["machines"].items())
                              + f"; seeds {', '.join(map(str, prov['seeds']))}. Ours: the seeds' mean (least-largest). "
                              "Timings (t_exe, t_iteration) are the cells' as they ran, up to one per core with "
                              "others beside them, so slower than a run alone: docs/benchmarks.md times runs alone.")]
    twin: dict[str, Any] = {"suite": suite["name"], "made": made, "members": {}}
    gaps: list[dict[str, Any]] = []
    missing: dict[str, dict[str, list[str]]] = {}
    for m in members:
        twin["members"][m.name] = {"grid": m.grid, "rows": m.folded}
        if not m.folded:
            doc += [B.h(m.name), B.p("(no cell finished yet)")]
            continue
        sec = _section(m)
        text = str(m.grid.get("description") or "").strip()
        if sec in PAPER_TABLES:
            table, label_key, names, title, shown, drawn = PAPER_TABLES[sec]
            doc += [B.h(title), *_para(text), *paper_table(m.folded, label_key, names,
                                                           [c for c in COLUMNS if c[0] in shown])]
            for col, label in drawn:
                path = beside(m.folded, label_key, names, col, label, figs / f"{table}_{col}.png")
                if path:
                    doc.append(B.img(path, f"The {table} table's {label}, ours beside the paper's"))
            gaps += _gaps(m, table, label_key, names, meta["gap"])
            missing[table] = _missing_rows(m, table, label_key, names)
            if missing[table]:
                doc.append(B.p("Rows of the paper's table with no finished cell here: " + "; ".join(
                    f"{mode} {', '.join(rows)}" for mode, rows in missing[table].items()) + "."))
        elif sec == "readings":
            blocks, data = readings_section(m, _flat(load_config(m.base)[0].model_dump(mode="json")))
            if not any(_section(x) == "readings" for x in members[: members.index(m)]):
                doc += [B.h("Readings of the paper decided by its tables"), B.p(
                    "Where the paper's text allows more than one mechanism, each reading is an option and every "
                    "cell of the paper's table it touches is run with each, 3 seeds. The distance of a reading is "
                    "the mean over every column of every cell of |ours - paper| / tolerance, the tolerance being "
                    "3 points of service, 15 s for t_wait, t_total and t_extra, and 10 % of the paper's value for "
                    "the other columns (timings left out): 1 is a value at the bar. The default is the closest.")]
            doc += blocks
            twin["members"][m.name]["readings"] = data
        elif sec == "stranding":
            frame = stranding(m)
            keys = [k for k in m.grid["axes"]]
            table = frame.groupby([k for k in keys if k in frame], sort=False, dropna=False).mean(numeric_only=True)
            doc += [B.h("No rebalancing: what strands the fleet"), *_para(text), B.table(
                [k.split(".")[-1] for k in keys] + ["never pick up", "last pickup before 06:00", "pick up after 20:00",
                                                    "service before 06:00 %", "service from 06:00 %"],
                [[*(str(i) for i in (idx if isinstance(idx, tuple) else (idx,))),
                  *(fmt(r[c], 1) for c in ("never_pick_up", "last_pickup_before_6h", "pick_up_after_20h",
                                           "service_before_6h_pct", "service_after_6h_pct"))]
                 for idx, r in table.iterrows()])]
            twin["members"][m.name]["stranding"] = frame.to_dict("records")
            doc += _generic(m)
        elif sec == "ilp":
            base_member = by_section.get(str(m.grid["baseline"])) if m.grid.get("baseline") else None
            blocks, data = ilp_section(base_member, m)
            title = "The ILP's gain and its rebalancer" + ("" if base_member else f" ({m.name})")
            doc += [B.h(title), *_para(text), *blocks]
            twin["members"][m.name]["gain"] = data
        elif sec == "cityscale":
            doc += [B.h(str(m.grid.get("title", m.name))), *_para(text), *_generic(m)]
            if m.grid.get("paper") == "nyc":  # ours beside the paper's against the fleet size
                for col, label in (("service_rate_pct", "service rate (%)"), ("t_exe_s", "t_exe (s)"),
                                   ("vmt_mi", "VMT per vehicle (mi)")):
                    path = against(m.folded, "fleet.size", col, label, figs / f"{m.name}_{col}_beside_paper.png",
                                   "ours (composite day)")
                    if path:
                        doc.append(B.img(path, f"{m.name}: {label} against the fleet size, ours (a composite day) "
                                               "and the paper's (its day)"))
            doc += _cityscale(m, figs)
            if m.grid.get("paper") == "nyc":
                gaps += _gaps(m, m.name, "fleet.size", {}, meta["gap"])
                missing[m.name] = _missing_fleets(m)
        else:
            titles = {"ablation": "Ablation: our own choices, one at a time"}
            doc += [B.h(titles.get(sec, m.name)), *_para(text)] + _generic(m)
    doc += [B.h("Differences over the bars (2 points of service, 15 s of delay)")]
    if gaps:
        doc.append(B.table(["table", "mode", "row", "column", "ours", "paper", "difference", "cause (measured)"],
                           [[g["table"], g["mode"], g["row"], g["column"], fmt(g["ours"], 2), fmt(g["paper"], 2),
                             fmt(g["difference"], 2), _cause(g)] for g in gaps]))
    else:
        doc.append(B.p("None: every cell is within the bars."))
    twin["gaps"] = gaps
    status = []
    for it in meta["item"]:
        st = it["status"]
        if st == "computed":
            own = [g for g in gaps if g["table"] == it.get("computed") and g["mode"] == it.get("mode", g["mode"])]
            member = by_section.get(it.get("computed", ""))
            done = bool(member and any(_mode(r) == it.get("mode", _mode(r)) for r in member.folded))
            absent = [f"{mode} {r}" for mode, rows in missing.get(it.get("computed", ""), {}).items() for r in rows
                      if mode == it.get("mode", mode)]
            why = []
            if own:
                why.append(f"{len(own)} differences over the bars: "
                           f"{sum(1 for g in own if g['explained'] == 'yes')} explained, "
                           f"{sum(1 for g in own if g['explained'] == 'partly')} partly")
            if absent:
                why.append(f"not run: {', '.join(absent)}")
            st = "not run" if not done else f"partly ({', '.join(why)})" if why else "reproduced"
        status.append({**it, "status": st})
    doc += [B.h("Every table and figure of the paper"),
            B.table(["item", "kind", "status", "where", "why"],
                    [[f"{it['id']}: {it['title']}", it["kind"], it["status"], it["where"], it["why"]] for it in status])]
    twin["items"] = status
    md = out / f"{suite['name']}.md"
    write_atomic(md, lambda tmp: tmp.write_text(B.markdown(doc, out)))
    write_atomic(out / f"{suite['name']}.html", lambda tmp: tmp.write_text(B.page(suite["name"], doc, CSS)))
    write_atomic(out / f"{suite['name']}.json",
                 lambda tmp: tmp.write_text(json.dumps(twin, indent=1, sort_keys=True, default=str) + "\n"))
    return md


def _cause(g: dict[str, Any]) -> str:
    """A gap's cause as the report writes it: explained, partly, or unexplained with what was ruled out."""
    if not g["cause"]:
        return "**unexplained**"
    lead = {"partly": "**partly explained**: ", "no": "**unexplained**; measured: "}.get(g["explained"], "")
    return lead + g["cause"]


def _para(text: str) -> list[B.Block]:
    """A paragraph, or nothing for no text."""
    return [B.p(text)] if text else []


def _cityscale(m: Member, figs: Path) -> list[B.Block]:
    """A city-scale member's extra tables and figures (:mod:`starsplus.analysis.cityscale`)."""
    import shutil

    from starsplus.analysis.cityscale import cityscale_parts
    from starsplus.datadir import resolve_path

    regions = resolve_path(m.grid["regions"], base=m.base.parent) if m.grid.get("regions") else None
    out: list[B.Block] = []
    for col in m.grid.get("report_figures", []):  # the member's own figures (a metric against its last axis)
        png = m.out / f"{m.name}_{col}.png"
        if png.exists():
            shutil.copyfile(png, figs / png.name)
            out.append(B.img(figs / png.name, f"{m.name}: {col} against {list(m.grid['axes'])[-1]}"))
    for part in cityscale_parts(m.grid, m.cells, m.out, regions):
        if part.figure is not None:
            shutil.copyfile(part.figure, figs / part.figure.name)
            out.append(B.img(figs / part.figure.name, part.title))
        else:
            out += [B.h(part.title, 3), B.table(part.head, part.rows), *_para(part.note)]
    return out


def _generic(m: Member) -> list[B.Block]:
    """A member's folded rows: its axes and columns, ours (mean and range) / the paper's where it has one."""
    keys = list(m.grid["axes"])
    cols = [c for c in COLUMNS if c[0] in m.grid.get("columns", [])]
    def cell(r: dict[str, Any], c: str, d: int) -> str:
        if c in WALK_COLUMNS and "constraints.max_walk_m" in r and mode_of(r) == "RP":
            return "-"  # no walking in RP
        return ours(r, c, d) + (f" / {fmt(r[f'{c} (paper)'], d)}" if r.get(f"{c} (paper)") is not None else "")

    body = [[*(str(r[k]) for k in keys), *(cell(r, c, d) for c, _, d in cols)] for r in m.folded]
    return [B.table([k.split(".")[-1] for k in keys] + [h for _, h, _ in cols], body)]
