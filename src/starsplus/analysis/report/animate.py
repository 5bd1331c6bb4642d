"""An interactive map animation of a run: one self-contained HTML file that works offline.

:func:`build_animation_data` turns a run directory into a compact, JSON-ready mapping for a time
window: every shown vehicle's driven path (each leg between two consecutive stops expanded into
its shortest path over ``edges.parquet``, timed by cumulative edge travel time and scaled to end
exactly at the stop's arrival), the vehicle state along it, the requests made in the window and
the riders walking to and from meeting points. :func:`write_animation` embeds it in the page
template ``animate_page.html`` (a hand-written canvas map, no external script).

Encoding (keeps a whole-day Manhattan run to a few MB for 30 minutes):

* coordinates are quantised to 1e-5 degree (about 1 m): ``lon = (x0 + x) / scale``;
* every position is a network node, referenced by its row in ``nodes`` (vehicles always stand
  on or drive between nodes; walkers walk a straight line between two nodes);
* times are whole seconds relative to the window start (negative: before the window).
"""

from __future__ import annotations

import html
import json
import math
import re
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from starsplus.analysis.report.series import STATES, stop_states
from starsplus.diskcache import write_atomic
from starsplus.errors import StarsError
from starsplus.rundir.read import RunDir

SCALE = 100_000  #: coordinate quantum: 1e-5 degree
_CHUNK_CELLS = 2_000_000  #: Dijkstra rows per chunk x nodes: about 24 MB of distances + predecessors, short calls
_DATA_TOKEN = "/*__STARSPLUS_DATA__*/"
_TITLE_TOKEN = "__STARSPLUS_TITLE__"
_CLOCK = re.compile(r"^\s*(\d{1,2}):(\d{2})(?::(\d{2}(?:\.\d*)?))?\s*$")


def parse_clock(text: str, start_datetime: str | None) -> float:
    """Seconds since the scenario start of a time given as ``"HH:MM[:SS]"`` or as seconds.

    Parameters
    ----------
    text : str
        A time of day (``"17:30"``, ``"08:05:30"``), or a number of seconds since the start
        (``"3600"``, ``"5400.5"``).
    start_datetime : str or None
        What time 0 was (``run.json`` ``start_datetime``, ISO format). Without it a time of day
        is read as that long after the start (the clock starts at 00:00).

    Returns
    -------
    float
        Seconds since the scenario start.

    Raises
    ------
    StarsError
        When ``text`` is neither form, or names a time of day before the start.
    """
    m = _CLOCK.match(str(text))
    if m is None:
        try:
            value = float(text)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value) or value < 0:
            raise StarsError(f"expected a time of day HH:MM[:SS] or a number of seconds >= 0, got {text!r}",
                             source="--start")
        return value
    h, mnt, sec = int(m[1]), int(m[2]), float(m[3] or 0)
    if h > 23 or mnt > 59 or sec >= 60:
        raise StarsError(f"not a time of day: {text!r} (expected HH:MM[:SS], 00:00 to 23:59:59)", source="--start")
    of_day = h * 3600 + mnt * 60 + sec
    start = _clock_origin(start_datetime)
    if of_day < start:
        if not start_datetime:
            raise StarsError(f"{text.strip()} is before the run's start ({_hhmmss(start)})", source="--start")
        of_day += 86400.0  # earlier than the start's time of day: the next day (a run past midnight)
    return of_day - start


def _clock_origin(start_datetime: str | None) -> float:
    """Seconds past midnight of time 0 (0 when unknown)."""
    if not start_datetime:
        return 0.0
    try:
        t = pd.Timestamp(start_datetime)
    except ValueError:
        return 0.0
    return float(t.hour * 3600 + t.minute * 60 + t.second + t.microsecond / 1e6)


def _hhmmss(s: float) -> str:
    s = round(s)
    return f"{s // 3600:02d}:{s // 60 % 60:02d}:{s % 60:02d}"


def busiest_hour_start(request_time_s: np.ndarray, start_datetime: str | None = None) -> float:
    """Start (seconds since the scenario start) of the clock hour with the most requests.

    Hours are clock hours when ``start_datetime`` is known (a run starting at 17:20 has hours
    starting at 18:00, 19:00, ...; the first one is clipped to the start). Ties go to the earliest.
    """
    t = np.asarray(request_time_s, dtype=np.float64)
    t = t[np.isfinite(t)]
    if t.size == 0:
        return 0.0
    past_hour = _clock_origin(start_datetime) % 3600.0
    hours = np.floor((t + past_hour) / 3600.0).astype(np.int64)
    busiest = int(np.argmax(np.bincount(hours - hours.min()))) + int(hours.min())
    return max(0.0, busiest * 3600.0 - past_hour)


class _Graph:
    """The driving network as a CSR matrix of travel times (seconds), nodes by row of ``nodes``."""

    def __init__(self, run: RunDir) -> None:
        edges = run.edges
        self.run = run
        self.n = len(run.nodes)
        src = self.node_rows(edges["source"].to_numpy(), "edges.parquet")
        tgt = self.node_rows(edges["target"].to_numpy(), "edges.parquet")
        w = edges["travel_time_s"].to_numpy(np.float64)
        # parallel edges: csr_matrix would add them up, a vehicle takes the fastest
        e = pd.DataFrame({"s": src, "t": tgt, "w": w})
        e = e[e["s"] != e["t"]].groupby(["s", "t"], sort=True)["w"].min().reset_index()
        self.matrix = csr_matrix((e["w"].to_numpy(), (e["s"].to_numpy(), e["t"].to_numpy())), shape=(self.n, self.n))

    def node_rows(self, ids: np.ndarray, table: str) -> np.ndarray:
        rows = self.run.node_rows(ids)
        if (rows < 0).any():
            raise StarsError(f"node id {ids[rows < 0][0]} is not in nodes.parquet", source=table)
        return rows.astype(np.int64)

    def interior_nodes(self, src: np.ndarray, tgt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nodes strictly inside the shortest path of each leg ``src[j] -> tgt[j]``.

        Returns ``(leg, node, frac)`` sorted by leg then driving order, where ``frac`` is the share
        of the leg's travel time driven on reaching the node. Dijkstra runs once per unique start
        node, in chunks (distances and predecessors of a chunk take about 24 MB).
        """
        starts, row_of_leg = np.unique(src, return_inverse=True)
        chunk = max(1, _CHUNK_CELLS // max(self.n, 1))
        legs_out, back_out, node_out, frac_out = [], [], [], []
        for c0 in range(0, len(starts), chunk):
            dist, pred = dijkstra(self.matrix, directed=True, indices=starts[c0:c0 + chunk], return_predecessors=True)
            legs = np.nonzero((row_of_leg >= c0) & (row_of_leg < c0 + chunk))[0]
            r = row_of_leg[legs] - c0
            total = dist[r, tgt[legs]]
            ok = np.isfinite(total) & (total > 0)  # same node or unreachable: no inside
            legs, r, total = legs[ok], r[ok], total[ok]
            # walk all legs back from their targets at once, one hop per pass
            cur = pred[r, tgt[legs]].astype(np.int64)
            active = np.nonzero(cur != src[legs])[0]
            back = 1
            while active.size:
                legs_out.append(legs[active])
                back_out.append(np.full(active.size, back))
                node_out.append(cur[active])
                frac_out.append(dist[r[active], cur[active]] / total[active])
                cur[active] = pred[r[active], cur[active]]
                active = active[cur[active] != src[legs[active]]]
                back += 1
        if not legs_out:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        leg, back_c, node, frac = (np.concatenate(a) for a in (legs_out, back_out, node_out, frac_out))
        order = np.lexsort((-back_c, leg))
        return leg[order], node[order], frac[order]


def _neighbours_keep(group: np.ndarray, t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Rows of a grouped, time-ordered sequence that matter for ``[lo, hi]``.

    A row is kept when the next row of its group is not before ``lo`` and the previous one is
    not after ``hi``: the one row before the window and the one after it are kept, so that a
    position can be interpolated at every instant of the window.
    """
    first = np.r_[True, group[1:] != group[:-1]]
    last = np.r_[group[1:] != group[:-1], True]
    prev_t = np.where(first, -np.inf, np.r_[-np.inf, t[:-1]])
    next_t = np.where(last, np.inf, np.r_[t[1:], np.inf])
    return (prev_t <= hi) & (next_t >= lo)


def _vehicle_tracks(run: RunDir, graph: _Graph, vehicles: np.ndarray, w0: float, w1: float) -> dict:
    """Each vehicle's points ``(node, t, state)`` over ``[w0, w1]``, flat with per-vehicle offsets."""
    st = run.stops.sort_values(["vehicle_id", "seq"], kind="stable").reset_index(drop=True)
    stay_state, leg_state = stop_states(st)[:2]
    veh = st["vehicle_id"].to_numpy(np.int64)
    arr = st["arrival_time"].to_numpy(np.float64)
    dep = st["departure_time"].to_numpy(np.float64)  # NaN: stayed until the end
    keep = np.isin(veh, vehicles) & _neighbours_keep(veh, arr, w0, w1)
    k = np.nonzero(keep)[0]  # contiguous per vehicle: the stops around the window
    node = graph.node_rows(st["node"].to_numpy()[k], "stops.parquet")
    v, a, d = veh[k], arr[k], dep[k]
    stays = np.isfinite(d) & (d > a)
    has_leg = np.r_[v[1:] == v[:-1], False]
    # arrival (sub 0), departure after a stay (sub 1), then the leg's inside nodes (sub 2, 3, ...)
    arr_state = np.where(stays | ~has_leg, stay_state[k], leg_state[k])
    legs = np.nonzero(has_leg)[0]
    leg, inner, frac = graph.interior_nodes(node[legs], node[legs + 1])
    t_dep, t_arr = np.where(np.isfinite(d[legs]), d[legs], a[legs]), a[legs + 1]
    leg_at = legs[leg]
    sub_inner = np.arange(leg.size) - np.searchsorted(leg, leg) + 2
    rows = np.r_[np.arange(k.size), np.nonzero(stays)[0], leg_at]
    sub = np.r_[np.zeros(k.size, np.int64), np.ones(int(stays.sum()), np.int64), sub_inner]
    pt_node = np.r_[node, node[stays], inner]
    pt_t = np.r_[a, d[stays], t_dep[leg] + frac * (t_arr[leg] - t_dep[leg])]
    pt_state = np.r_[arr_state, leg_state[k][stays], leg_state[k][leg_at]]
    order = np.lexsort((sub, rows))
    pv, pn, pt, ps = v[rows][order], pt_node[order], pt_t[order], pt_state[order]
    t_int = np.rint(pt - w0).astype(np.int64)
    # the same place at the same second twice: keep the later row (its state is the one that lasts)
    dup = np.r_[(pv[1:] == pv[:-1]) & (pn[1:] == pn[:-1]) & (t_int[1:] == t_int[:-1]), False]
    pv, pn, pt, t_int, ps = pv[~dup], pn[~dup], pt[~dup], t_int[~dup], ps[~dup]
    sel = _neighbours_keep(pv, pt, w0, w1)
    pv, pn, t_int, ps = pv[sel], pn[sel], t_int[sel], ps[sel]
    offsets = np.searchsorted(pv, vehicles, side="left")
    return {"id": vehicles.tolist(), "offset": np.r_[offsets, pv.size].tolist(),
            "node": pn.tolist(), "t": t_int.tolist(), "state": ps.tolist()}


def _rel(t: np.ndarray, w0: float) -> list:
    """Times relative to the window start, whole seconds; None where missing."""
    return [None if not math.isfinite(x) else int(x) for x in np.rint(t - w0)]


def _requests_and_walkers(run: RunDir, graph: _Graph, vehicles: np.ndarray, w0: float, w1: float) -> tuple[dict, dict]:
    """Requests made in ``[w0, w1)`` and the walks that overlap ``[w0, w1]``."""
    rq = run.requests.sort_values(["request_time", "request_id"], kind="stable")
    served = (rq["status"] == "served").to_numpy()
    veh = pd.to_numeric(rq["vehicle_id"]).to_numpy(np.float64, na_value=np.nan)
    # riders of vehicles not shown would wait for, or step out of, a vehicle that never comes
    shown = ~served | np.isin(veh, vehicles)
    rq, served, veh = rq[shown], served[shown], veh[shown]
    f = {c: pd.to_numeric(rq[c]).to_numpy(np.float64, na_value=np.nan)
         for c in ("request_time", "pickup_time", "dropoff_time", "walk_pickup_m", "walk_dropoff_m",
                   "pickup_node", "dropoff_node")}
    t_req = f["request_time"]
    origin = graph.node_rows(rq["origin_node"].to_numpy(), "requests.parquet")
    dest = graph.node_rows(rq["destination_node"].to_numpy(), "requests.parquet")
    pick = np.full(len(rq), -1, np.int64)
    drop = np.full(len(rq), -1, np.int64)
    pick[served] = graph.node_rows(f["pickup_node"][served].astype(np.int64), "requests.parquet")
    drop[served] = graph.node_rows(f["dropoff_node"][served].astype(np.int64), "requests.parquet")
    inside = (t_req >= w0) & (t_req < w1)
    ids = rq["request_id"].to_numpy(np.int64)
    requests = {"id": ids[inside].tolist(), "t": _rel(t_req[inside], w0), "origin": origin[inside].tolist(),
                "dest": dest[inside].tolist(), "served": served[inside].astype(int).tolist(),
                "pickup_node": pick[inside].tolist(), "dropoff_node": drop[inside].tolist(),
                "pickup_t": _rel(f["pickup_time"][inside], w0), "dropoff_t": _rel(f["dropoff_time"][inside], w0),
                "vehicle": [None if not math.isfinite(x) else int(x) for x in veh[inside]]}
    resolved = run.run.get("resolved", {})
    speed = float(resolved.get("walk_speed_mps") or run.config.get("constraints", {}).get("walk_speed_mps") or 1.4)
    c_run = float(resolved.get("compute_delay_s") or 0.0)
    # to the meeting point: leaves once the decision is made, waits there until boarding
    wp = served & (np.nan_to_num(f["walk_pickup_m"]) > 0) & (origin != pick)
    board = f["pickup_time"][wp]
    p0 = np.minimum(t_req[wp] + c_run, board)
    p1 = np.minimum(p0 + f["walk_pickup_m"][wp] / speed, board)
    # from the dropoff point: leaves on alighting
    wd = served & (np.nan_to_num(f["walk_dropoff_m"]) > 0) & (drop != dest)
    d0 = f["dropoff_time"][wd]
    d1 = d0 + f["walk_dropoff_m"][wd] / speed
    walks = pd.DataFrame({"request": np.r_[ids[wp], ids[wd]], "from": np.r_[origin[wp], drop[wd]],
                          "to": np.r_[pick[wp], dest[wd]], "t0": np.r_[p0, d0], "t1": np.r_[p1, d1],
                          "t2": np.r_[board, d1]})
    walks = walks[(walks["t0"] <= w1) & (walks["t2"] >= w0)].sort_values(["t0", "request", "t2"], kind="stable")
    walkers = {"request": walks["request"].tolist(), "from": walks["from"].tolist(), "to": walks["to"].tolist(),
               **{c: _rel(walks[c].to_numpy(), w0) for c in ("t0", "t1", "t2")}, "speed_mps": speed}
    return requests, walkers


def build_animation_data(run_dir: str | Path, start_s: float | None = None, duration_s: float = 1800,
                         max_vehicles: int | None = None) -> dict:
    """The animation of a run directory over a time window, as a JSON-ready mapping.

    Parameters
    ----------
    run_dir : str or Path
        A run directory written by ``starsplus run``.
    start_s : float, optional
        Window start, seconds since the scenario start (see :func:`parse_clock` for clock
        times). Default: the start of the clock hour with the most requests.
    duration_s : float
        Window length, seconds (default 30 minutes).
    max_vehicles : int, optional
        Show only the vehicles with the lowest ids (default: all). Requests served by the
        others are left out too; rejected requests are all shown.

    Returns
    -------
    dict
        ``meta`` (name, window, clock), ``nodes`` (quantised coordinates), ``streets`` (node-row
        pairs), ``vehicles`` (flat ``node``/``t``/``state`` arrays with per-vehicle ``offset``),
        ``requests`` and ``walkers``; times are whole seconds relative to the window start.

    Raises
    ------
    StarsError
        On a missing or damaged file, or a window or vehicle count out of range.
    """
    run = RunDir(Path(run_dir))
    start_dt = run.run.get("start_datetime") or None
    try:
        duration_s = float(duration_s)
    except (TypeError, ValueError):
        duration_s = math.nan
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise StarsError(f"the window must be longer than 0 s (got {duration_s!r})", source="duration_s")
    if max_vehicles is not None and max_vehicles < 1:
        raise StarsError(f"must be at least 1 (got {max_vehicles})", source="max_vehicles")
    w0 = busiest_hour_start(run.requests["request_time"].to_numpy(np.float64), start_dt) if start_s is None \
        else float(start_s)
    end = run.horizon_s  # the demand horizon, or the last stop after it
    if not (math.isfinite(w0) and 0 <= w0 <= end):
        raise StarsError(f"window start {w0:g} s is outside the run (0 to {end:g} s)", source="start_s")
    duration = math.ceil(duration_s)
    w1 = w0 + duration
    graph = _Graph(run)
    vehicles = np.sort(run.vehicles["vehicle_id"].to_numpy(np.int64))
    n_total = int(vehicles.size)
    if max_vehicles is not None:
        vehicles = vehicles[:max_vehicles]
    nodes = run.nodes
    qx = np.rint(nodes["lon"].to_numpy(np.float64) * SCALE).astype(np.int64)
    qy = np.rint(nodes["lat"].to_numpy(np.float64) * SCALE).astype(np.int64)
    x0, y0 = (int(q.min()) if q.size else 0 for q in (qx, qy))
    requests, walkers = _requests_and_walkers(run, graph, vehicles, w0, w1)
    meta = {"name": run.label, "start_datetime": start_dt, "window_start_s": w0, "duration_s": duration,
            "clock_origin_s": _clock_origin(start_dt) if start_dt else None, "states": list(STATES),
            "vehicles_total": n_total, "walking": run.walking, "horizon_s": end}
    return {"meta": meta,
            "nodes": {"scale": SCALE, "x0": x0, "y0": y0, "x": (qx - x0).tolist(), "y": (qy - y0).tolist()},
            "streets": run.street_pairs().ravel().tolist(),
            "vehicles": _vehicle_tracks(run, graph, vehicles, w0, w1), "requests": requests, "walkers": walkers}


def vehicle_track(data: dict, k: int) -> pd.DataFrame:
    """The ``k``-th shown vehicle's points as columns ``lon, lat`` (degrees), ``t`` (s), ``node``, ``state``."""
    veh, nodes = data["vehicles"], data["nodes"]
    lo, hi = veh["offset"][k], veh["offset"][k + 1]
    n = np.asarray(veh["node"][lo:hi], dtype=np.int64)
    return pd.DataFrame({"lon": (nodes["x0"] + np.asarray(nodes["x"])[n]) / nodes["scale"],
                         "lat": (nodes["y0"] + np.asarray(nodes["y"])[n]) / nodes["scale"],
                         "t": veh["t"][lo:hi], "node": n, "state": veh["state"][lo:hi]})


def render_html(data: dict, basemap: bool = True) -> str:
    """The page: the template with ``data`` embedded as JSON (``<`` escaped so it cannot end the script)."""
    template = resources.files("starsplus.analysis.report").joinpath("animate_page.html").read_text(encoding="utf-8")
    payload = json.dumps({**data, "basemap": bool(basemap)}, separators=(",", ":"), ensure_ascii=False,
                         allow_nan=False).replace("<", "\\u003c")
    head, tail = template.split(_DATA_TOKEN)  # split first: neither the title nor the data is ever searched
    return head.replace(_TITLE_TOKEN, html.escape(str(data["meta"]["name"]))) + payload + tail


def write_animation(run_dir: str | Path, out_path: str | Path | None = None, start_s: float | None = None,
                    duration_s: float = 1800, max_vehicles: int | None = None, basemap: bool = True) -> Path:
    """Write the animation of a run as one self-contained HTML file; returns its path.

    Parameters
    ----------
    run_dir : str or Path
        A run directory.
    out_path : str or Path, optional
        The HTML file (default ``<run_dir>/animation.html``).
    start_s, duration_s, max_vehicles
        The window and the vehicles shown, as in :func:`build_animation_data`.
    basemap : bool
        Draw OpenStreetMap tiles under the streets when the browser is online (the page works
        the same without them).
    """
    data = build_animation_data(run_dir, start_s=start_s, duration_s=duration_s, max_vehicles=max_vehicles)
    out = Path(out_path) if out_path is not None else Path(run_dir) / "animation.html"
    out.parent.mkdir(parents=True, exist_ok=True)
    page = render_html(data, basemap=basemap)
    write_atomic(out, lambda tmp: tmp.write_text(page, encoding="utf-8"))
    return out
