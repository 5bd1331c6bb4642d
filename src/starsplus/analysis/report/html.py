"""``starsplus report`` and ``starsplus compare``: self-contained HTML pages of one run or several.

Each page is one HTML file with its charts embedded (``data:`` URIs, so it can be mailed or
opened offline) and the same charts written as PNGs beside it (``<page>_files/``). The
comparison puts the runs side by side: the metrics with each run's difference from the first
(the baseline) coloured by whether it is better or worse, the best value of each row in bold, and
the settings that differ between the runs.
"""

from __future__ import annotations

import base64
import html
import io
import shutil
from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from starsplus import __version__
from starsplus.analysis.report import maps, plots
from starsplus.diskcache import write_atomic
from starsplus.rundir.atomic import partial_dir, replace_dir
from starsplus.rundir.metrics import metrics_by_region, region_of
from starsplus.rundir.read import RunDir, load_runs

# (metric key, label, digits, better): +1 higher is better, -1 lower is better, 0 neither
METRICS: list[tuple[str, str, int, int]] = [
    ("n_requests", "requests", 0, 0), ("n_served", "served", 0, 1), ("service_rate_pct", "service rate (%)", 2, 1),
    ("t_wait_s", "wait, mean (s)", 1, -1), ("t_wait_s_p90", "wait, p90 (s)", 1, -1),
    ("t_extra_s", "in-vehicle delay, mean (s)", 1, -1), ("t_extra_s_p90", "in-vehicle delay, p90 (s)", 1, -1),
    ("t_total_s", "total delay, mean (s)", 1, -1), ("t_total_s_p90", "total delay, p90 (s)", 1, -1),
    ("w_pick_m", "walk to pickup, mean (m)", 1, -1), ("w_drop_m", "walk from dropoff, mean (m)", 1, -1),
    ("vmt_mi", "miles per vehicle", 2, -1), ("vmt_empty_mi", "empty miles per vehicle", 2, -1),
    ("vmt_rebalance_mi", "rebalancing miles per vehicle", 2, 0), ("d_hold_s", "hold per vehicle (s)", 1, -1),
    ("vmt_plus_d_hold_mi", "VMT + d_hold (mi)", 2, -1), ("occ", "riders on board per vehicle", 3, 1),
    ("bph", "boardings per vehicle-hour", 3, 1), ("t_exe_s", "simulation wall time (s)", 1, -1),
    ("t_iteration_s", "mean batch computation (s)", 3, -1),
]

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px auto;max-width:1180px;color:#222}
h1{font-size:1.6em;margin-bottom:.2em} h2{font-size:1.2em;margin-top:1.8em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;font-size:.9em;margin:.6em 0} td,th{padding:3px 10px;border-bottom:1px solid #eee}
th{text-align:left;background:#f6f6f6} td.num{text-align:right;font-variant-numeric:tabular-nums}
.better{color:#1a7f37} .worse{color:#cf222e} .best{font-weight:700} .muted{color:#777;font-size:.85em}
img{max-width:100%;border:1px solid #eee;margin:.4em 0} code{background:#f6f6f6;padding:0 3px}
"""


def metric_values(run: RunDir) -> dict:
    """``metrics.json`` with the timings of ``run.json`` (simulation wall time, batch computation)."""
    m = dict(run.metrics)
    timings = run.run.get("timings_s", {})
    if "simulate_s" in timings:
        m["t_exe_s"] = timings["simulate_s"]
    if "t_iteration_mean_s" in timings:
        m["t_iteration_s"] = timings["t_iteration_mean_s"]
    return m


def _fmt(value, digits: int) -> str:
    if value is None:
        return "–"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return f"{value:,.{digits}f}"
    return html.escape(str(value))


def _figure(fig, folder: Path, name: str) -> str:
    """Save ``fig`` as ``folder/name.png`` and return an ``<img>`` with it embedded."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    data = buf.getvalue()
    (folder / f"{name}.png").write_bytes(data)  # into the hidden folder that :func:`_publish` puts in place
    return f'<img alt="{name}" src="data:image/png;base64,{base64.b64encode(data).decode()}">'


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _summary(runs: list[RunDir]) -> str:
    """What each run was: folder, scenario, mode, dispatcher, fleet, time span, version (a column per run)."""
    def rows(run: RunDir) -> dict[str, str]:
        cfg = run.config
        reasons = run.metrics.get("rejected_by_reason") or {}
        return {"run directory": str(run.path), "scenario": str(cfg.get("name", "")),
                "mode": "RPMP (meeting points)" if run.walking else "RP",
                "dispatcher / rebalancer": f"{cfg.get('dispatch', {}).get('strategy', '?')} / "
                                           f"{cfg.get('rebalance', {}).get('strategy', '?')}",
                "fleet": f"{len(run.vehicles):,} vehicles, capacity {cfg.get('fleet', {}).get('capacity', '?')}",
                "start": str(run.run.get("start_datetime") or "–"), "horizon": f"{run.horizon_s / 3600:.2f} h",
                "starsplus": str(run.run.get("starsplus_version", "?")),
                "rejected by reason": ", ".join(f"{k}: {v:,}" for k, v in reasons.items()) or "–"}
    table = [rows(r) for r in runs]
    head = "" if len(runs) == 1 else "<tr><th></th>" + "".join(f"<th>{html.escape(r.label)}</th>" for r in runs) + "</tr>"
    body = "".join(f"<tr><th>{k}</th>" + "".join(f"<td>{html.escape(t[k])}</td>" for t in table) + "</tr>"
                   for k in table[0])
    return f"<table>{head}{body}</table>"


def _metrics_table(runs: list[RunDir]) -> str:
    values = [metric_values(r) for r in runs]
    head = "<tr><th>metric</th>" + "".join(f"<th>{html.escape(r.label)}</th>" for r in runs) + "</tr>"
    body = []
    for key, label, digits, better in METRICS:
        vals = [v.get(key) for v in values]
        if all(x is None for x in vals):
            continue
        nums = [x for x in vals if isinstance(x, (int, float))]
        best = (max(nums) if better > 0 else min(nums)) if better and len(runs) > 1 and nums else None
        cells = []
        for i, x in enumerate(vals):
            cls = "num best" if best is not None and x == best else "num"
            text = _fmt(x, digits)
            base = vals[0]
            if i > 0 and isinstance(x, (int, float)) and isinstance(base, (int, float)):
                diff = x - base
                sign = "better" if diff * better > 0 else "worse" if diff * better < 0 else "muted"
                pct = f", {100 * diff / abs(base):+.1f} %" if base else ""
                text += f' <span class="{sign}">({diff:+,.{digits}f}{pct})</span>'
            cells.append(f'<td class="{cls}">{text}</td>')
        body.append(f"<tr><td>{html.escape(label)} <span class='muted'>{key}</span></td>{''.join(cells)}</tr>")
    return f"<table>{head}{''.join(body)}</table>"


def _differences(runs: list[RunDir]) -> str:
    flat = [_flatten(r.config) for r in runs]
    keys = sorted(set().union(*flat) - {"output.dir", "data_dir"})
    rows = [k for k in keys if len({repr(f.get(k)) for f in flat}) > 1]
    if not rows:
        return "<p>The runs have the same configuration.</p>"
    head = "<tr><th>setting</th>" + "".join(f"<th>{html.escape(r.label)}</th>" for r in runs) + "</tr>"
    body = "".join("<tr><td><code>" + html.escape(k) + "</code></td>"
                   + "".join(f"<td>{html.escape(repr(f.get(k)))}</td>" for f in flat) + "</tr>" for k in rows)
    return f"<table>{head}{body}</table>"


REGION_COLUMNS = [("n_requests", "requests", 0), ("service_rate_pct", "served %", 2), ("t_wait_s", "wait s", 1),
                  ("t_total_s", "total delay s", 1), ("w_pick_m", "walk to pickup m", 1)]


def regions_of(runs: list[RunDir], regions: Path | str | None, region_field: str | None = None) -> dict | None:
    """The regions to split the metrics by, or None (no split).

    Parameters
    ----------
    runs : list of RunDir
        The runs of the page.
    regions : Path or str, optional
        A polygon file (GeoJSON in any coordinate system it names, a ``.shp`` or a ``.zip``
        holding one: :func:`starsplus.inputs.clip.read_named_polygons`). Default: the polygons
        the first run's network was clipped to (``network.clip``, e.g. the NYC boroughs), when
        that file is here; else no split.
    region_field : str, optional
        The property (``.dbf`` field) naming the regions, e.g. ``"zone"``; default: the first of
        ``name``, ``borough``, ``zone``, ``region``... every feature has.

    Returns
    -------
    dict or None
        Region name -> its lon/lat polygons.
    """
    from starsplus.datadir import resolve_path
    from starsplus.errors import StarsError
    from starsplus.inputs.clip import read_named_polygons

    if regions is not None:
        return read_named_polygons(regions, region_field)
    clip = runs[0].config.get("network", {}).get("clip")
    if not clip:
        return None
    try:
        path = resolve_path(clip, data=runs[0].config.get("data_dir"))
    except StarsError:  # no data directory here (the run was made elsewhere): no split then
        return None
    return read_named_polygons(path, region_field) if path.is_file() else None


def _regions_table(runs: list[RunDir], regions: dict) -> str:
    """Metrics by region of origin, a group of columns per run."""
    tables = []
    for run in runs:
        lon, lat = run.lonlat(run.requests["origin_node"].to_numpy(np.float64))
        tables.append(metrics_by_region(run.requests, region_of(lon, lat, regions)).set_index("region"))
    names = list(dict.fromkeys(name for t in tables for name in t.index))
    head = "<tr><th>region of origin</th>" + "".join(
        f"<th>{html.escape(label)}{'' if len(runs) == 1 else ' · ' + html.escape(r.label)}</th>"
        for r in runs for _, label, _ in REGION_COLUMNS) + "</tr>"
    body = []
    for name in names:
        cells = []
        for t in tables:
            for key, _, digits in REGION_COLUMNS:
                v = t[key].get(name) if name in t.index else None
                cells.append(f'<td class="num">{_fmt(None if v is None or pd.isna(v) else v, digits)}</td>')
        body.append(f"<tr><td>{html.escape(str(name))}</td>{''.join(cells)}</tr>")
    return f"<table>{head}{''.join(body)}</table>"


Section = tuple[str, str, Callable[[list[RunDir]], object]]


def _sections(runs: list[RunDir]) -> list[Section]:
    out: list[Section] = [
        ("Delays and walks (served requests)", "distributions", plots.distributions),
        ("Requests over the day", "requests", plots.requests_over_time),
        ("Fleet states over the day", "fleet_states", plots.fleet_states),
        ("Occupancy over the day", "occupancy", plots.occupancy),
        ("Miles driven", "vmt", plots.vmt_split),
        ("Where riders were picked up, and where requests were rejected", "map_pickups", maps.pickups_and_rejections),
    ]
    if any(r.walking for r in runs):
        walkers = [r for r in runs if r.walking]
        out.append(("Walks to the meeting points (RPMP)", "map_walks", lambda _: maps.walks(walkers)))
    return out


def _page(title: str, intro: str, runs: list[RunDir], folder: Path, after: str = "",
          regions: dict | None = None) -> str:
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
             f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1>", intro,
             "<h2>Metrics</h2>", _metrics_table(runs)]
    if regions:
        parts += ["<h2>By region of origin</h2>", _regions_table(runs, regions)]
    parts.append(after)
    for heading, name, draw in _sections(runs):
        parts.append(f"<h2>{html.escape(heading)}</h2>{_figure(draw(runs), folder, name)}")
    parts.append(f"<p class='muted'>Written by starsplus {html.escape(__version__)} from the run "
                 "directories alone; metric definitions in starsplus's docs/outputs.md ('Metrics').</p></body></html>")
    return "\n".join(parts)


def _publish(out: Path, build: Callable[[Path], str]) -> Path:
    """Write the page ``out`` and its PNG folder ``<stem>_files/``, each whole or not at all.

    ``build(folder)`` draws the charts into a hidden sibling of the folder and returns the page;
    the folder then replaces the earlier one in one step (:func:`starsplus.rundir.atomic.replace_dir`),
    and the page (self-contained: the charts are embedded) replaces its own.
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    folder = out.with_name(out.stem + "_files")
    tmp = partial_dir(folder)
    try:
        page = build(tmp)
        replace_dir(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    write_atomic(out, lambda t: t.write_text(page, encoding="utf-8"))
    return out


def write_report(run_dir: Path | str, out: Path | str | None = None, regions: Path | str | None = None,
                 region_field: str | None = None) -> Path:
    """The HTML report of one run: ``<run_dir>/report.html`` by default, PNGs in ``report_files/``.

    ``regions``: a polygon file of named regions (GeoJSON, ``.shp`` or a zipped shapefile) to
    split the metrics by region of origin, named by their ``region_field`` property (default:
    the polygons the network was clipped to, when the run had ``network.clip``):
    :func:`regions_of`.
    """
    run = RunDir(Path(run_dir))
    out = Path(out) if out else run.path / "report.html"
    shapes = regions_of([run], regions, region_field)
    return _publish(out, lambda folder: _page(f"starsplus run: {run.label}", _summary([run]), [run], folder,
                                              regions=shapes))


def write_comparison(run_dirs: list[Path | str], out: Path | str = "compare.html",
                     labels: list[str] | None = None, regions: Path | str | None = None,
                     region_field: str | None = None) -> Path:
    """The side-by-side HTML page of several runs (the first is the baseline of the differences);
    ``regions`` and ``region_field`` as in :func:`write_report`."""
    runs = load_runs(list(run_dirs), labels)
    out = Path(out)
    intro = ("<p>" + ", ".join(f"<b>{html.escape(r.label)}</b>" for r in runs) + ". Differences are from the "
             f"first run, <b>{html.escape(runs[0].label)}</b>: <span class='better'>green</span> is better, "
             "<span class='worse'>red</span> worse; the best value of each row is in bold.</p>")
    after = "<h2>Settings that differ</h2>" + _differences(runs) + "<h2>Runs</h2>" + _summary(runs)
    shapes = regions_of(runs, regions, region_field)
    return _publish(out, lambda folder: _page(f"starsplus comparison: {len(runs)} runs", intro, runs, folder, after,
                                              shapes))
