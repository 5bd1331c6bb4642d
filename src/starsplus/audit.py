"""Independent audit of a run directory: re-check every constraint from the files alone.

The audit reads only the run directory (``requests``, ``stops``, ``vehicles``, ``nodes``,
``edges``, ``metrics.json``, ``run.json``) and recomputes every shortest path itself with
``scipy.sparse.csgraph.dijkstra`` on ``edges.parquet``. It deliberately imports nothing of the
simulator (fleet, insertion, dispatch, simulate, oracle, output): a bug there cannot hide itself.

Checks (each one :class:`Check`, in this order):

1. ``accounting``: one row per request (``run.json`` demand and ``metrics.json`` agree), unique
   ids, valid status, a reject reason exactly for rejected rows, served rows carry their vehicle,
   nodes and times and rejected rows carry none.
2. ``time windows``: boarding after the request, wait <= T_wait, direct time = the audit's own
   shortest time between the pickup and dropoff nodes (origin and destination when rejected),
   in-vehicle time >= direct time, total delay <= T_total (and extra <= T_extra
   when configured), and the ``wait_s``/``extra_s``/``total_delay_s`` columns agree with the times.
3. ``walking``: walks <= D_w; RP (D_w = 0): pickup/dropoff at origin/destination with no walk;
   RPMP: each walk is the shortest distance on the undirected network; and no vehicle leaves a
   pickup before the rider can have walked there.
4. ``stops vs requests``: each served request has exactly one pickup and one dropoff row, on its
   vehicle, at its nodes, in order, at its times, with +/- its passengers; no passenger rows for
   rejected or unknown requests.
5. ``route continuity``: each vehicle starts at its initial node at time 0, ``seq`` is 0..n-1,
   times never go back, and every leg takes exactly the shortest travel time.
6. ``capacity``: occupancy along each route stays within 0..capacity and ends at 0.
7. ``distances``: ``vehicles.parquet`` distances (total, occupied, empty, rebalancing, passenger),
   hold time and served counts match the routes (lengths along shortest-time paths).
8. ``metrics``: ``metrics.json`` counts, service rate and mean delays match the requests table.

Tolerances: times 1e-3 s + 1e-6 relative (the simulator's matrix is float32), constraint limits
1e-6 s (wait) and 1e-3 s (delays), distances 0.5 % or 1 m. Each kind of violation is listed at
most :data:`MAX_LISTED` times per check; the rest are counted in :attr:`Check.not_listed`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .errors import StarsError

MAX_LISTED = 1000  #: violations of one kind listed per check (the rest are only counted)
TIME_ABS, TIME_REL = 1e-3, 1e-6  #: tolerance of a recomputed travel time
DIST_REL, DIST_ABS = 0.005, 1.0  #: tolerance of a recomputed distance
METRES_PER_MILE = 1609.344
_BUDGET = 8_000_000  #: Dijkstra rows x nodes held at once (~100 MB with predecessors)

ACCOUNTING = "accounting"
TIME_WINDOWS = "time windows"
WALKING = "walking"
STOPS = "stops vs requests"
CONTINUITY = "route continuity"
CAPACITY = "capacity"
DISTANCES = "distances"
METRICS = "metrics"
CHECK_NAMES = (ACCOUNTING, TIME_WINDOWS, WALKING, STOPS, CONTINUITY, CAPACITY, DISTANCES, METRICS)

REQUEST_COLUMNS = ("request_id", "request_time", "origin_node", "destination_node", "passengers", "status",
                   "reject_reason", "vehicle_id", "pickup_node", "dropoff_node", "pickup_time", "dropoff_time",
                   "walk_pickup_m", "walk_dropoff_m", "direct_time_s", "wait_s", "extra_s", "total_delay_s")
STOP_COLUMNS = ("vehicle_id", "seq", "node", "arrival_time", "departure_time", "kind", "request_id", "passengers")
VEHICLE_COLUMNS = ("vehicle_id", "capacity", "initial_node", "distance_m", "distance_occupied_m", "distance_empty_m",
                   "distance_rebalance_m", "passenger_distance_m", "hold_s", "served_requests")
NODE_COLUMNS = ("node_id",)
EDGE_COLUMNS = ("source", "target", "length_m", "travel_time_s")
STOP_KINDS = ("start", "pickup", "dropoff", "rebalance", "waypoint", "deactivate", "idle")


# --------------------------------------------------------------------------------------------
# report


@dataclass
class Check:
    """One check: its name and one line per violation found."""

    name: str
    violations: list[str] = field(default_factory=list)
    not_listed: int = 0  #: further violations beyond :data:`MAX_LISTED` per kind, counted only

    @property
    def ok(self) -> bool:
        return not self.violations and not self.not_listed

    @property
    def n_violations(self) -> int:
        return len(self.violations) + self.not_listed

    def add(self, message: str) -> None:
        self.violations.append(message)

    def flag(self, mask: np.ndarray, message: Callable[[int], str]) -> None:
        """Add ``message(i)`` for every ``i`` where ``mask`` is true (at most MAX_LISTED of them)."""
        idx = np.flatnonzero(np.asarray(mask, dtype=bool))
        self.violations.extend(message(int(i)) for i in idx[:MAX_LISTED])
        self.not_listed += max(0, idx.size - MAX_LISTED)


@dataclass
class AuditReport:
    """All checks of one run directory."""

    run_dir: Path
    checks: list[Check]
    summary: str
    elapsed_s: float = 0.0

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def n_violations(self) -> int:
        return sum(c.n_violations for c in self.checks)

    def check(self, name: str) -> Check:
        """The check called ``name`` (one of :data:`CHECK_NAMES`)."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)


# --------------------------------------------------------------------------------------------
# reading


def _read_table(run_dir: Path, name: str, columns: Iterable[str]) -> pd.DataFrame:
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


def _read_json(run_dir: Path, name: str) -> dict:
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


def _close(a: np.ndarray, b: np.ndarray, abs_tol: float, rel_tol: float) -> np.ndarray:
    """Elementwise |a - b| <= abs + rel * max(|a|, |b|); NaN compares unequal (inf == inf)."""
    with np.errstate(invalid="ignore"):
        same = a == b
        near = np.abs(a - b) <= abs_tol + rel_tol * np.maximum(np.abs(a), np.abs(b))
        return same | (np.isfinite(a) & np.isfinite(b) & near)


def _g(x: float) -> str:
    """A value for a message."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "NaN"
    return f"{x:.6g}" if abs(x) < 1e6 else f"{x:,.1f}"


# --------------------------------------------------------------------------------------------
# shortest paths


@dataclass
class _Graph:
    n: int
    csr: csr_matrix  # travel times, fastest of parallel edges
    keys: np.ndarray  # sorted u * n + v of csr's edges
    length: np.ndarray  # length_m of those edges
    walk: csr_matrix  # length_m, shortest of parallel edges (used undirected)


def _build_graph(nodes: pd.DataFrame, edges: pd.DataFrame, run_dir: Path) -> tuple[pd.Index, _Graph]:
    node_ids, valid = _ints(nodes["node_id"])
    where = str(run_dir / "nodes.parquet")
    if not valid.all():
        raise StarsError("node_id must be integers", source=where)
    index = pd.Index(node_ids)
    if not index.is_unique:
        raise StarsError(f"duplicate node_id {int(index[index.duplicated()][0])}", source=where)
    n = len(index)
    where = str(run_dir / "edges.parquet")
    src_ids, ok_s = _ints(edges["source"])
    dst_ids, ok_t = _ints(edges["target"])
    u = index.get_indexer(src_ids)
    v = index.get_indexer(dst_ids)
    bad = ~ok_s | ~ok_t | (u < 0) | (v < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise StarsError(f"{int(bad.sum()):,} edge(s) with an endpoint not in nodes.parquet "
                         f"(first: row {i}, {edges['source'].iloc[i]} -> {edges['target'].iloc[i]})", source=where)
    tt = _floats(edges["travel_time_s"])
    ln = _floats(edges["length_m"])
    bad = ~(np.isfinite(tt) & (tt >= 0) & np.isfinite(ln) & (ln >= 0))
    if bad.any():
        raise StarsError(f"{int(bad.sum()):,} edge(s) with a negative or missing travel_time_s/length_m "
                         f"(first: row {int(np.flatnonzero(bad)[0])})", source=where)
    keep = u != v
    u, v, tt, ln = u[keep].astype(np.int64), v[keep].astype(np.int64), tt[keep], ln[keep]
    order = np.lexsort((ln, tt, v, u))  # per (u, v): fastest first, then shortest
    u, v, tt, ln = u[order], v[order], tt[order], ln[order]
    key = u * n + v
    first = np.r_[True, key[1:] != key[:-1]] if key.size else np.zeros(0, bool)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, u[first] + 1, 1)
    indptr = np.cumsum(indptr)
    csr = csr_matrix((tt[first], v[first].astype(np.int32), indptr), shape=(n, n))
    # walking: the shortest of parallel edges (either direction; dijkstra is run undirected)
    wk = pd.DataFrame({"k": key, "l": ln}).groupby("k", sort=True)["l"].min()
    wk_u, wk_v = wk.index.to_numpy() // max(n, 1), wk.index.to_numpy() % max(n, 1)
    walk = csr_matrix((wk.to_numpy(), (wk_u, wk_v)), shape=(n, n))
    return index, _Graph(n, csr, key[first], ln[first], walk)


def _pair_query(graph: csr_matrix, n: int, src: np.ndarray, dst: np.ndarray, limit: np.ndarray, *,
                directed: bool = True, need_len: np.ndarray | None = None,
                keys: np.ndarray | None = None, length: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Shortest distances ``src[i] -> dst[i]`` (inf when beyond ``limit[i]``), and optionally lengths.

    Dijkstra runs once per distinct source, in chunks of sources with similar limits so that at
    most ``_BUDGET`` distances are held at once (never an n x n matrix for a large network).
    ``need_len[i]``: also follow the predecessor tree back and sum ``length`` (aligned with
    ``keys = u * n + v``) along the path found; NaN where not asked or not reached.
    """
    m = src.shape[0]
    dist = np.full(m, np.inf)
    plen = np.full(m, np.nan)
    if m == 0:
        return dist, plen
    limit = np.where(np.isnan(limit), np.inf, np.maximum(limit, 0.0))
    sources, inv = np.unique(src, return_inverse=True)
    src_limit = np.full(sources.shape[0], -np.inf)
    np.maximum.at(src_limit, inv, limit)
    by_limit = np.argsort(src_limit, kind="stable")  # chunk sources of similar reach together
    rank = np.empty_like(by_limit)
    rank[by_limit] = np.arange(by_limit.size)
    pair_rank = rank[inv]
    pair_order = np.argsort(pair_rank, kind="stable")
    sorted_rank = pair_rank[pair_order]
    want_len = need_len is not None and bool(np.any(need_len))
    chunk = max(1, _BUDGET // max(n, 1))
    for lo in range(0, sources.shape[0], chunk):
        hi = min(lo + chunk, sources.shape[0])
        chunk_src = sources[by_limit[lo:hi]]
        lim = float(src_limit[by_limit[hi - 1]])
        kw = {"limit": lim} if np.isfinite(lim) else {}
        res = dijkstra(graph, directed=directed, indices=chunk_src, return_predecessors=want_len, **kw)
        d, pred = res if want_len else (res, None)
        a, b = np.searchsorted(sorted_rank, [lo, hi])
        pairs = pair_order[a:b]
        rows = pair_rank[pairs] - lo
        dist[pairs] = d[rows, dst[pairs]]
        if want_len:
            sel = pairs[need_len[pairs] & np.isfinite(dist[pairs])]
            plen[sel] = _path_lengths(pred, pair_rank[sel] - lo, src[sel], dst[sel], n, keys, length)
        del d, pred, res
    return dist, plen


def _path_lengths(pred: np.ndarray, rows: np.ndarray, src: np.ndarray, dst: np.ndarray, n: int,
                  keys: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Sum of edge lengths along the predecessor trees from ``dst`` back to ``src`` (all walkers at once)."""
    total = np.zeros(rows.shape[0])
    cur = dst.astype(np.int64).copy()
    active = np.flatnonzero(cur != src)
    for _ in range(n + 1):
        if active.size == 0:
            break
        p = pred[rows[active], cur[active]].astype(np.int64)
        lost = p < 0
        if lost.any():  # cannot happen for a reached node; guard against an endless walk
            total[active[lost]] = np.nan
            active = active[~lost]
            p = p[~lost]
        e = np.searchsorted(keys, p * n + cur[active])
        total[active] += length[np.minimum(e, keys.size - 1)]
        cur[active] = p
        active = active[p != src[active]]
    return total


# --------------------------------------------------------------------------------------------
# the audit


def audit_run(run_dir: str | Path) -> AuditReport:
    """Audit a run directory; see the module docstring for the checks.

    Raises
    ------
    StarsError
        When a file is missing or unreadable, or lacks a column or key the audit needs.
    """
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise StarsError("run directory not found", source=str(run_dir))
    req_df = _read_table(run_dir, "requests.parquet", REQUEST_COLUMNS)
    stops_df = _read_table(run_dir, "stops.parquet", STOP_COLUMNS)
    veh_df = _read_table(run_dir, "vehicles.parquet", VEHICLE_COLUMNS)
    nodes_df = _read_table(run_dir, "nodes.parquet", NODE_COLUMNS)
    edges_df = _read_table(run_dir, "edges.parquet", EDGE_COLUMNS)
    metrics = _read_json(run_dir, "metrics.json")
    run_info = _read_json(run_dir, "run.json")
    run_path, met_path = run_dir / "run.json", run_dir / "metrics.json"
    limits = {k: _number(run_info, f"resolved.{k}", run_path)
              for k in ("max_wait_s", "max_total_delay_s", "max_walk_m", "walk_speed_mps")}
    max_extra = (run_info.get("config", {}).get("constraints", {}) or {}).get("max_extra_s")
    n_demand = _number(run_info, "demand.requests", run_path)

    index, net = _build_graph(nodes_df, edges_df, run_dir)
    a = _Audit(req_df, stops_df, veh_df, index, net, limits, max_extra, n_demand, metrics, met_path)
    checks = a.run()
    summary = (f"{len(req_df):,} requests, {len(veh_df):,} vehicles, {len(stops_df):,} stops checked "
               f"({a.n_legs:,} legs, network of {net.n:,} nodes)")
    return AuditReport(run_dir, checks, summary, time.perf_counter() - t0)


class _Audit:
    """The arrays of one run directory and the checks on them."""

    def __init__(self, req_df, stops_df, veh_df, index: pd.Index, net: _Graph, limits: dict,
                 max_extra, n_demand: float, metrics: dict, met_path: Path) -> None:
        self.index, self.net, self.limits, self.max_extra = index, net, limits, max_extra
        self.n_demand, self.metrics, self.met_path = n_demand, metrics, met_path
        self.checks = {name: Check(name) for name in CHECK_NAMES}
        self._requests(req_df)
        self._vehicles(veh_df)
        self._stops(stops_df)

    # ---- arrays

    def _node(self, ids: np.ndarray, valid: np.ndarray) -> np.ndarray:
        out = np.full(ids.shape[0], -1, dtype=np.int64)
        if valid.any():
            out[valid] = self.index.get_indexer(ids[valid])
        return out

    def _requests(self, df: pd.DataFrame) -> None:
        self.n_req = len(df)
        self.rid, self.rid_ok = _ints(df["request_id"])
        self.rtime = _floats(df["request_time"])
        self.o_id, ok = _ints(df["origin_node"])
        self.o = self._node(self.o_id, ok)
        self.d_id, ok = _ints(df["destination_node"])
        self.d = self._node(self.d_id, ok)
        self.pas, self.pas_ok = _ints(df["passengers"])
        self.status = _strings(df["status"])
        self.reason_null = df["reject_reason"].isna().to_numpy()
        self.rveh, self.rveh_ok = _ints(df["vehicle_id"])
        self.p_id, self.p_ok = _ints(df["pickup_node"])
        self.p = self._node(self.p_id, self.p_ok)
        self.q_id, self.q_ok = _ints(df["dropoff_node"])
        self.q = self._node(self.q_id, self.q_ok)
        self.ptime = _floats(df["pickup_time"])
        self.dtime = _floats(df["dropoff_time"])
        self.walk_p = _floats(df["walk_pickup_m"])
        self.walk_d = _floats(df["walk_dropoff_m"])
        self.direct = _floats(df["direct_time_s"])
        self.wait_col = _floats(df["wait_s"])
        self.extra_col = _floats(df["extra_s"])
        self.total_col = _floats(df["total_delay_s"])
        self.reason = _strings(df["reject_reason"])
        self.served = self.status == "served"
        # the ride's end points: pickup and dropoff nodes when served (the meeting points in RPMP),
        # origin and destination otherwise; direct_time_s is the shortest time between them
        self.ra = np.where(self.served & (self.p >= 0), self.p, self.o)
        self.rb = np.where(self.served & (self.q >= 0), self.q, self.d)

    def _vehicles(self, df: pd.DataFrame) -> None:
        self.n_veh = len(df)
        self.vid, self.vid_ok = _ints(df["vehicle_id"])
        self.cap, _ = _ints(df["capacity"])
        ini, ok = _ints(df["initial_node"])
        self.v_init_id = ini
        self.v_init = self._node(ini, ok)
        self.vcols = {c: _floats(df[c]) for c in VEHICLE_COLUMNS[3:]}

    def _stops(self, df: pd.DataFrame) -> None:
        veh, veh_ok = _ints(df["vehicle_id"])
        seq, seq_ok = _ints(df["seq"])
        self.s_bad_key = np.flatnonzero(~veh_ok | ~seq_ok)
        order = np.lexsort((seq, veh))  # by vehicle, then seq (stable for equal keys)
        self.s_row = order  # row number in the file, for messages
        self.s_veh, self.s_seq = veh[order], seq[order]
        node_id, ok = _ints(df["node"])
        self.s_node_id = node_id[order]
        self.s_node = self._node(node_id, ok)[order]
        self.s_arr = _floats(df["arrival_time"])[order]
        self.s_dep = _floats(df["departure_time"])[order]
        self.s_kind = _strings(df["kind"])[order]
        rq, rq_ok = _ints(df["request_id"])
        self.s_req, self.s_req_ok = rq[order], rq_ok[order]
        p, p_ok = _ints(df["passengers"])
        self.s_pas, self.s_pas_ok = p[order], p_ok[order]
        k = len(df)
        self.n_stops = k
        self.first = np.r_[True, self.s_veh[1:] != self.s_veh[:-1]] if k else np.zeros(0, bool)
        self.last = np.r_[self.s_veh[1:] != self.s_veh[:-1], True] if k else np.zeros(0, bool)
        start = np.maximum.accumulate(np.where(self.first, np.arange(k), 0)) if k else np.zeros(0, np.int64)
        self.pos = np.arange(k) - start  # position of the row within its vehicle's route
        # vehicles table row of each stop row (-1: unknown vehicle)
        vidx = pd.Index(self.vid)
        if not vidx.is_unique:
            vidx = vidx.drop_duplicates()
        self.vindex = vidx
        self.s_vrow = vidx.get_indexer(self.s_veh) if k else np.zeros(0, np.int64)

    # ---- messages

    def _r(self, i: int) -> str:
        return f"request {self.rid[i]}" if self.rid_ok[i] else f"requests row {i}"

    def _s(self, k: int) -> str:
        return f"vehicle {self.s_veh[k]} seq {self.s_seq[k]}"

    # ---- shortest paths (one Dijkstra pass for all travel-time pairs)

    def _shortest_times(self) -> None:
        k = self.n_stops
        leg = ~self.last & (self.s_node >= 0) & (np.r_[self.s_node[1:], 0] >= 0) if k else np.zeros(0, bool)
        self.leg_from = np.flatnonzero(leg)  # row k of a leg k -> k+1
        lf, lt = self.leg_from, self.leg_from + 1
        self.n_legs = int((~self.last).sum()) if k else 0
        claimed = self.s_arr[lt] - self.s_dep[lf]
        leg_limit = claimed + TIME_ABS + TIME_REL * np.abs(self.s_arr[lt]) + 1.0
        dr = np.flatnonzero((self.ra >= 0) & (self.rb >= 0))
        self.direct_rows = dr
        dir_limit = self.direct[dr] + TIME_ABS + TIME_REL * np.abs(self.direct[dr]) + 1.0
        src = np.r_[self.s_node[lf], self.ra[dr]]
        dst = np.r_[self.s_node[lt], self.rb[dr]]
        need_len = np.r_[np.ones(lf.size, bool), np.zeros(dr.size, bool)]
        dist, plen = _pair_query(self.net.csr, self.net.n, src, dst, np.r_[leg_limit, dir_limit],
                                 need_len=need_len, keys=self.net.keys, length=self.net.length)
        self.leg_time, self.leg_len = dist[: lf.size], plen[: lf.size]
        self.direct_audit = np.full(self.n_req, np.nan)
        self.direct_audit[dr] = dist[lf.size:]

    # ---- checks

    def run(self) -> list[Check]:
        self._shortest_times()
        self.check_accounting()
        self.check_time_windows()
        self._match_stops()
        self.check_walking()
        self.check_stops_requests()
        self.check_continuity()
        self.check_capacity()
        self.check_distances()
        self.check_metrics()
        return list(self.checks.values())

    def check_accounting(self) -> None:
        c = self.checks[ACCOUNTING]
        n = self.n_req
        if n != self.n_demand:
            c.add(f"requests.parquet has {n:,} rows but run.json demand.requests is {int(self.n_demand):,}")
        n_met = self.metrics.get("n_requests")
        if n_met != n:
            c.add(f"requests.parquet has {n:,} rows but metrics.json n_requests is {n_met}")
        c.flag(~self.rid_ok, lambda i: f"requests row {i}: request_id missing or not an integer")
        dup = pd.Series(self.rid).duplicated(keep="first").to_numpy() & self.rid_ok
        c.flag(dup, lambda i: f"{self._r(i)}: request_id appears more than once (row {i})")
        bad_status = (self.status != "served") & (self.status != "rejected")
        c.flag(bad_status, lambda i: f"{self._r(i)}: status {self.status[i]!r} is neither 'served' nor 'rejected'")
        c.flag(self.served & ~self.reason_null,
               lambda i: f"{self._r(i)}: served but has reject_reason {self.reason[i]!r}")
        rejected = self.status == "rejected"
        c.flag(rejected & self.reason_null, lambda i: f"{self._r(i)}: rejected without a reject_reason")
        c.flag(~self.pas_ok | (self.pas < 1), lambda i: f"{self._r(i)}: passengers {self.pas[i]} is not >= 1")
        c.flag(~np.isfinite(self.rtime), lambda i: f"{self._r(i)}: request_time missing")
        for name, ids, idx in (("origin_node", self.o_id, self.o), ("destination_node", self.d_id, self.d)):
            c.flag(idx < 0, lambda i, name=name, ids=ids: f"{self._r(i)}: {name} {ids[i]} is not a network node")
        fields = {"vehicle_id": self.rveh_ok, "pickup_node": self.p_ok, "dropoff_node": self.q_ok,
                  "pickup_time": np.isfinite(self.ptime), "dropoff_time": np.isfinite(self.dtime),
                  "walk_pickup_m": np.isfinite(self.walk_p), "walk_dropoff_m": np.isfinite(self.walk_d),
                  "wait_s": np.isfinite(self.wait_col), "extra_s": np.isfinite(self.extra_col),
                  "total_delay_s": np.isfinite(self.total_col)}
        for name, present in fields.items():
            c.flag(self.served & ~present, lambda i, name=name: f"{self._r(i)}: served but {name} is missing")
            c.flag(rejected & present, lambda i, name=name: f"{self._r(i)}: rejected but has a {name}")
        c.flag(self.served & np.isnan(self.direct), lambda i: f"{self._r(i)}: direct_time_s missing")
        for name, ok, idx, ids in (("pickup_node", self.p_ok, self.p, self.p_id),
                                   ("dropoff_node", self.q_ok, self.q, self.q_id)):
            c.flag(self.served & ok & (idx < 0),
                   lambda i, name=name, ids=ids: f"{self._r(i)}: {name} {ids[i]} is not a network node")
        unknown = self.served & self.rveh_ok & (self.vindex.get_indexer(self.rveh) < 0)
        c.flag(unknown, lambda i: f"{self._r(i)}: vehicle_id {self.rveh[i]} is not in vehicles.parquet")
        c.flag(~self.vid_ok, lambda i: f"vehicles.parquet row {i}: vehicle_id missing")
        vdup = pd.Series(self.vid).duplicated().to_numpy()
        c.flag(vdup, lambda i: f"vehicle {self.vid[i]}: appears more than once in vehicles.parquet")

    def check_time_windows(self) -> None:
        c = self.checks[TIME_WINDOWS]
        lim = self.limits
        s = self.served & np.isfinite(self.ptime) & np.isfinite(self.dtime) & np.isfinite(self.rtime)
        with np.errstate(invalid="ignore"):
            wait = self.ptime - self.rtime
            c.flag(s & (wait < -1e-9), lambda i: f"{self._r(i)}: boards at {_g(self.ptime[i])} s, before its "
                                                f"request time {_g(self.rtime[i])} s")
            c.flag(s & (self.dtime < self.ptime - 1e-9),
                   lambda i: f"{self._r(i)}: dropped off at {_g(self.dtime[i])} s, before boarding at "
                             f"{_g(self.ptime[i])} s")
            c.flag(s & (wait > lim["max_wait_s"] + 1e-6),
                   lambda i: f"{self._r(i)} (vehicle {self.rveh[i]}): wait {_g(wait[i])} s > max_wait_s "
                             f"{_g(lim['max_wait_s'])}")
            direct = self.direct_audit
            known = (self.ra >= 0) & (self.rb >= 0)  # a missing direct_time_s is an accounting violation
            bad = known & np.isfinite(self.direct) & ~_close(self.direct, direct, TIME_ABS, TIME_REL)
            c.flag(bad, lambda i: f"{self._r(i)}: direct_time_s {_g(self.direct[i])} but the shortest time "
                                  f"{self.p_id[i] if self.served[i] else self.o_id[i]} -> "
                                  f"{self.q_id[i] if self.served[i] else self.d_id[i]} is "
                                  + (_g(direct[i]) if np.isfinite(direct[i]) else f"> {_g(self.direct[i])}") + " s")
            ride = self.dtime - self.ptime
            c.flag(s & known & (ride - direct < -TIME_ABS - TIME_REL * np.abs(self.dtime)),
                   lambda i: f"{self._r(i)} (vehicle {self.rveh[i]}): rides {_g(ride[i])} s, less than the "
                             f"shortest time {_g(direct[i])} s from pickup to dropoff")
            total = self.dtime - self.rtime - direct
            c.flag(s & known & (total > lim["max_total_delay_s"] + 1e-3),
                   lambda i: f"{self._r(i)} (vehicle {self.rveh[i]}): total delay {_g(total[i])} s > "
                             f"max_total_delay_s {_g(lim['max_total_delay_s'])}")
            if isinstance(self.max_extra, (int, float)) and not isinstance(self.max_extra, bool):
                extra = ride - direct
                c.flag(s & known & (extra > self.max_extra + 1e-3),
                       lambda i: f"{self._r(i)} (vehicle {self.rveh[i]}): in-vehicle delay {_g(extra[i])} s > "
                                 f"max_extra_s {_g(self.max_extra)}")
            tol = lambda a, b: _close(a, b, 1e-6, 1e-9)  # the columns are derived in float64
            c.flag(s & ~tol(self.wait_col, wait),
                   lambda i: f"{self._r(i)}: wait_s {_g(self.wait_col[i])} but pickup_time - request_time = "
                             f"{_g(wait[i])}")
            extra_f = ride - self.direct
            c.flag(s & ~tol(self.extra_col, extra_f),
                   lambda i: f"{self._r(i)}: extra_s {_g(self.extra_col[i])} but dropoff_time - pickup_time - "
                             f"direct_time_s = {_g(extra_f[i])}")
            total_f = self.dtime - self.rtime - self.direct
            c.flag(s & ~tol(self.total_col, total_f),
                   lambda i: f"{self._r(i)}: total_delay_s {_g(self.total_col[i])} but dropoff_time - request_time "
                             f"- direct_time_s = {_g(total_f[i])}")

    def _match_stops(self) -> None:
        """For each request, its pickup and dropoff stop rows (-1: none or more than one)."""
        self.p_row = np.full(self.n_req, -1, np.int64)
        self.q_row = np.full(self.n_req, -1, np.int64)
        self.p_count = np.zeros(self.n_req, np.int64)
        self.q_count = np.zeros(self.n_req, np.int64)
        self.s_rq = np.full(self.n_stops, -1, np.int64)  # requests row of each stop row
        rindex = pd.Index(self.rid[self.rid_ok])
        rrows = np.flatnonzero(self.rid_ok)
        if not rindex.is_unique:
            keep = ~rindex.duplicated()
            rindex, rrows = rindex[keep], rrows[keep]
        if self.n_stops:
            hit = rindex.get_indexer(self.s_req)
            self.s_rq = np.where(self.s_req_ok & (hit >= 0), rrows[np.maximum(hit, 0)], -1)
        for kind, rows, counts in (("pickup", self.p_row, self.p_count), ("dropoff", self.q_row, self.q_count)):
            ks = np.flatnonzero((self.s_kind == kind) & (self.s_rq >= 0))
            np.add.at(counts, self.s_rq[ks], 1)
            rows[self.s_rq[ks]] = ks
            rows[counts != 1] = -1

    def check_walking(self) -> None:
        c = self.checks[WALKING]
        lim = self.limits
        max_walk = lim["max_walk_m"]
        s = self.served
        with np.errstate(invalid="ignore"):
            for name, w in (("walk_pickup_m", self.walk_p), ("walk_dropoff_m", self.walk_d)):
                c.flag(s & (w < 0), lambda i, name=name, w=w: f"{self._r(i)}: {name} {_g(w[i])} is negative")
                c.flag(s & (w > max_walk + 1e-6),
                       lambda i, name=name, w=w: f"{self._r(i)}: {name} {_g(w[i])} m > max_walk_m {_g(max_walk)}")
            if max_walk == 0:
                c.flag(s & self.p_ok & (self.p_id != self.o_id),
                       lambda i: f"{self._r(i)}: pickup_node {self.p_id[i]} is not its origin {self.o_id[i]} "
                                 "(max_walk_m = 0)")
                c.flag(s & self.q_ok & (self.q_id != self.d_id),
                       lambda i: f"{self._r(i)}: dropoff_node {self.q_id[i]} is not its destination "
                                 f"{self.d_id[i]} (max_walk_m = 0)")
            else:
                for name, a, b, w in (("walk_pickup_m", self.o, self.p, self.walk_p),
                                      ("walk_dropoff_m", self.q, self.d, self.walk_d)):
                    rows = np.flatnonzero(s & (a >= 0) & (b >= 0) & np.isfinite(w))
                    reach = np.maximum(w[rows], max_walk)  # walks are short: search a little beyond D_w
                    lim_w = reach + TIME_ABS + TIME_REL * reach + 1.0
                    dist, _ = _pair_query(self.net.walk, self.net.n, a[rows], b[rows], lim_w, directed=False)
                    full = np.full(self.n_req, np.nan)
                    full[rows] = dist
                    bad = np.zeros(self.n_req, bool)
                    bad[rows] = ~_close(w[rows], dist, TIME_ABS, TIME_REL)
                    c.flag(bad, lambda i, name=name, w=w, full=full: (
                        f"{self._r(i)}: {name} {_g(w[i])} m but the shortest walk is "
                        + (_g(full[i]) if np.isfinite(full[i]) else f"> {_g(w[i])}") + " m"))
            # the vehicle leaves the pickup only once the rider can be there
            pr = self.p_row
            rows = np.flatnonzero(s & (pr >= 0) & np.isfinite(self.walk_p))
            dep = self.s_dep[pr[rows]]
            ready = self.rtime[rows] + self.walk_p[rows] / lim["walk_speed_mps"]
            early = np.zeros(self.n_req, bool)
            early[rows] = dep < ready - 1e-6
            ready_all = np.full(self.n_req, np.nan)
            ready_all[rows] = ready
            c.flag(early, lambda i: f"{self._r(i)} ({self._s(pr[i])}): leaves the pickup at "
                                    f"{_g(self.s_dep[pr[i]])} s, before the rider can have walked there "
                                    f"({_g(ready_all[i])} s)")

    def check_stops_requests(self) -> None:
        c = self.checks[STOPS]
        kind = self.s_kind
        pax = (kind == "pickup") | (kind == "dropoff")
        c.flag(pax & ~self.s_req_ok, lambda k: f"{self._s(k)}: {kind[k]} row without a request_id")
        c.flag(~pax & self.s_req_ok, lambda k: f"{self._s(k)}: {kind[k]} row has request_id {self.s_req[k]}")
        c.flag(pax & self.s_req_ok & (self.s_rq < 0),
               lambda k: f"{self._s(k)}: {kind[k]} row for unknown request {self.s_req[k]}")
        rq = np.maximum(self.s_rq, 0)
        c.flag(pax & (self.s_rq >= 0) & ~self.served[rq],
               lambda k: f"{self._s(k)}: {kind[k]} row for request {self.s_req[k]}, which is not served")
        s = self.served
        for name, counts in (("pickup", self.p_count), ("dropoff", self.q_count)):
            c.flag(s & (counts != 1), lambda i, name=name, counts=counts: (
                f"{self._r(i)}: served but has {counts[i]} {name} rows in stops.parquet"))
        pr, qr = self.p_row, self.q_row
        both = np.flatnonzero(s & (pr >= 0) & (qr >= 0))
        bad = np.zeros(self.n_req, bool)

        def flag_rows(cond: np.ndarray, message: Callable[[int], str]) -> None:
            bad[:] = False
            bad[both] = cond
            c.flag(bad, message)

        P, Q = pr[both], qr[both]
        flag_rows(~self.rveh_ok[both] | (self.s_veh[P] != self.rveh[both]) | (self.s_veh[Q] != self.rveh[both]),
                  lambda i: f"{self._r(i)}: vehicle_id {self.rveh[i]} but picked up by vehicle "
                            f"{self.s_veh[pr[i]]} and dropped off by vehicle {self.s_veh[qr[i]]}")
        flag_rows(~self.p_ok[both] | (self.s_node_id[P] != self.p_id[both]),
                  lambda i: f"{self._r(i)} ({self._s(pr[i])}): pickup row at node {self.s_node_id[pr[i]]}, "
                            f"pickup_node is {self.p_id[i]}")
        flag_rows(~self.q_ok[both] | (self.s_node_id[Q] != self.q_id[both]),
                  lambda i: f"{self._r(i)} ({self._s(qr[i])}): dropoff row at node {self.s_node_id[qr[i]]}, "
                            f"dropoff_node is {self.q_id[i]}")
        flag_rows((self.s_veh[P] == self.s_veh[Q]) & (self.s_seq[P] >= self.s_seq[Q]),
                  lambda i: f"{self._r(i)} (vehicle {self.s_veh[pr[i]]}): pickup at seq {self.s_seq[pr[i]]} is not "
                            f"before dropoff at seq {self.s_seq[qr[i]]}")
        flag_rows(~_close(self.s_dep[P], self.ptime[both], 1e-6, 1e-9),
                  lambda i: f"{self._r(i)} ({self._s(pr[i])}): pickup row departs at {_g(self.s_dep[pr[i]])} s, "
                            f"pickup_time is {_g(self.ptime[i])} s")
        flag_rows(~_close(self.s_arr[Q], self.dtime[both], 1e-6, 1e-9),
                  lambda i: f"{self._r(i)} ({self._s(qr[i])}): dropoff row arrives at {_g(self.s_arr[qr[i]])} s, "
                            f"dropoff_time is {_g(self.dtime[i])} s")
        flag_rows(~self.s_pas_ok[P] | (self.s_pas[P] != self.pas[both]),
                  lambda i: f"{self._r(i)} ({self._s(pr[i])}): pickup row boards {self.s_pas[pr[i]]} passengers, "
                            f"the request has {self.pas[i]}")
        flag_rows(~self.s_pas_ok[Q] | (self.s_pas[Q] != -self.pas[both]),
                  lambda i: f"{self._r(i)} ({self._s(qr[i])}): dropoff row has passengers {self.s_pas[qr[i]]}, "
                            f"expected {-self.pas[i]}")

    def check_continuity(self) -> None:
        c = self.checks[CONTINUITY]
        k = self.n_stops
        c.flag(np.isin(np.arange(k), self.s_bad_key) if self.s_bad_key.size else np.zeros(k, bool),
               lambda j: f"stops.parquet row {j}: vehicle_id or seq missing")
        known = self.s_vrow >= 0
        c.flag(self.first & ~known, lambda j: f"vehicle {self.s_veh[j]}: has stop rows but is not in vehicles.parquet")
        has_rows = np.zeros(self.n_veh, bool)
        has_rows[self.s_vrow[known]] = True
        c.flag(~has_rows & self.vid_ok, lambda i: f"vehicle {self.vid[i]}: no rows in stops.parquet")
        # seq must be 0..n-1 per vehicle: report the first offending row of each vehicle
        off = self.s_seq != self.pos
        first_off = off & (pd.Series(off.astype(np.int64)).groupby(self.s_veh).cumsum().to_numpy() == 1)
        c.flag(first_off, lambda j: f"vehicle {self.s_veh[j]}: seq is not 0..n-1 (row {self.pos[j]} has seq "
                                    f"{self.s_seq[j]})")
        kinds_ok = np.isin(self.s_kind, np.array(STOP_KINDS, dtype=object))
        c.flag(~kinds_ok, lambda j: f"{self._s(j)}: unknown kind {self.s_kind[j]!r}")
        c.flag(self.s_node < 0, lambda j: f"{self._s(j)}: node {self.s_node_id[j]} is not a network node")
        vr = np.maximum(self.s_vrow, 0)
        c.flag(self.first & (self.s_kind != "start"),
               lambda j: f"vehicle {self.s_veh[j]}: first row is {self.s_kind[j]!r}, not 'start'")
        c.flag(self.first & known & (self.s_node_id != self.v_init_id[vr]),
               lambda j: f"vehicle {self.s_veh[j]}: starts at node {self.s_node_id[j]}, initial_node is "
                         f"{self.v_init_id[vr[j]]}")
        c.flag(self.first & ~(self.s_arr == 0),
               lambda j: f"vehicle {self.s_veh[j]}: start row arrival_time {_g(self.s_arr[j])}, not 0")
        c.flag(~self.first & (self.s_kind == "start"), lambda j: f"{self._s(j)}: a 'start' row after the first row")
        c.flag(~np.isfinite(self.s_arr), lambda j: f"{self._s(j)}: arrival_time missing")
        dep_nan = np.isnan(self.s_dep)
        c.flag(dep_nan & ~self.last, lambda j: f"{self._s(j)}: departure_time missing on a row that is not the "
                                               "vehicle's last")
        with np.errstate(invalid="ignore"):
            c.flag(self.s_dep < self.s_arr - 1e-9,
                   lambda j: f"{self._s(j)}: departs at {_g(self.s_dep[j])} s before arriving at {_g(self.s_arr[j])} s")
            nxt_arr = np.r_[self.s_arr[1:], np.nan] if k else np.zeros(0)
            back = ~self.last & (nxt_arr < self.s_dep - 1e-9)
            c.flag(back, lambda j: f"{self._s(j)}: departs at {_g(self.s_dep[j])} s but reaches the next stop at "
                                   f"{_g(nxt_arr[j])} s")
        # legs: arrival[k+1] == departure[k] + shortest time
        lf, lt = self.leg_from, self.leg_from + 1
        expect = self.s_dep[lf] + self.leg_time
        with np.errstate(invalid="ignore"):
            bad_leg = np.isfinite(self.s_dep[lf]) & ~back[lf] & ~_close(self.s_arr[lt], expect, TIME_ABS, TIME_REL)
        lt_all = np.full(k, np.nan)
        lt_all[lf] = self.leg_time
        bad = np.zeros(k, bool)
        bad[lf] = bad_leg

        def leg_msg(j: int) -> str:
            t = lt_all[j]
            shortest = f"{_g(t)} s" if np.isfinite(t) else f"more than {_g(self.s_arr[j + 1] - self.s_dep[j])} s"
            return (f"{self._s(j)} -> {self.s_seq[j + 1]}: leaves node {self.s_node_id[j]} at {_g(self.s_dep[j])} s "
                    f"and reaches node {self.s_node_id[j + 1]} at {_g(self.s_arr[j + 1])} s "
                    f"({_g(self.s_arr[j + 1] - self.s_dep[j])} s), the shortest time is {shortest}")

        c.flag(bad, leg_msg)

    def check_capacity(self) -> None:
        c = self.checks[CAPACITY]
        kind = self.s_kind
        pas = np.where(self.s_pas_ok, self.s_pas, 0)
        c.flag((kind == "pickup") & (pas <= 0), lambda j: f"{self._s(j)}: pickup boards {pas[j]} passengers")
        c.flag((kind == "dropoff") & (pas >= 0), lambda j: f"{self._s(j)}: dropoff has passengers {pas[j]}, "
                                                             "expected < 0")
        other = (kind != "pickup") & (kind != "dropoff")
        c.flag(other & (pas != 0), lambda j: f"{self._s(j)}: {kind[j]} row has passengers {pas[j]}, expected 0")
        occ = pd.Series(pas).groupby(self.s_veh).cumsum().to_numpy() if self.n_stops else np.zeros(0, np.int64)
        self.occ = occ
        known = self.s_vrow >= 0
        cap = np.where(known, self.cap[np.maximum(self.s_vrow, 0)], np.iinfo(np.int64).max)
        c.flag(occ > cap, lambda j: f"{self._s(j)}: {occ[j]} passengers on board, capacity {cap[j]}")
        c.flag(occ < 0, lambda j: f"{self._s(j)}: {occ[j]} passengers on board (negative)")
        c.flag(self.last & (occ != 0), lambda j: f"vehicle {self.s_veh[j]}: ends with {occ[j]} passengers on board")

    def check_distances(self) -> None:
        c = self.checks[DISTANCES]
        k, nv = self.n_stops, self.n_veh
        lf = self.leg_from
        ok_veh = np.ones(nv, bool)  # vehicles whose every leg has a length
        known = self.s_vrow >= 0
        legs_all = ~self.last & known
        has_len = np.zeros(k, bool)
        has_len[lf] = np.isfinite(self.leg_len)
        missing = legs_all & ~has_len
        ok_veh[self.s_vrow[missing]] = False
        sel = lf[known[lf] & np.isfinite(self.leg_len)]
        length = np.zeros(k)
        length[lf] = np.where(np.isfinite(self.leg_len), self.leg_len, 0.0)
        vr = self.s_vrow[sel]
        ln = length[sel]
        onboard = self.occ[sel]  # passengers on board while driving leg k -> k+1
        rebal = (self.s_kind[sel + 1] == "rebalance") & (onboard == 0)
        sums = {
            "distance_m": np.bincount(vr, ln, nv),
            "distance_occupied_m": np.bincount(vr, np.where(onboard > 0, ln, 0.0), nv),
            "distance_rebalance_m": np.bincount(vr, np.where(rebal, ln, 0.0), nv),
            "passenger_distance_m": np.bincount(vr, ln * np.maximum(onboard, 0), nv),
        }
        sums["distance_empty_m"] = sums["distance_m"] - sums["distance_occupied_m"]
        for name in ("distance_m", "distance_occupied_m", "distance_empty_m", "distance_rebalance_m",
                     "passenger_distance_m"):
            got, want = self.vcols[name], sums[name]
            bad = ok_veh & self.vid_ok & ~(np.abs(got - want) <= np.maximum(DIST_ABS, DIST_REL * np.abs(want)))
            c.flag(bad, lambda i, name=name, got=got, want=want: (
                f"vehicle {self.vid[i]}: {name} {got[i]:,.1f} but its route measures {want[i]:,.1f} "
                "(shortest-time paths)"))
        hold_rows = (self.s_kind == "pickup") & known & np.isfinite(self.s_dep)
        hold = np.bincount(self.s_vrow[hold_rows], (self.s_dep - self.s_arr)[hold_rows], nv) if k else np.zeros(nv)
        got = self.vcols["hold_s"]
        bad = self.vid_ok & ~_close(got, hold, TIME_ABS, TIME_REL)
        c.flag(bad, lambda i: f"vehicle {self.vid[i]}: hold_s {_g(got[i])} but its pickups held {_g(hold[i])} s")
        vrow = self.vindex.get_indexer(self.rveh)
        rows = self.served & self.rveh_ok & (vrow >= 0)
        served = np.bincount(vrow[rows], minlength=nv)
        got = self.vcols["served_requests"]
        c.flag(self.vid_ok & (got != served),
               lambda i: f"vehicle {self.vid[i]}: served_requests {_g(got[i])} but requests.parquet has {served[i]}")

    def check_metrics(self) -> None:
        c = self.checks[METRICS]
        m, s = self.metrics, self.served
        n, n_served = self.n_req, int(s.sum())

        def expect(key: str, want, rel: float = 1e-6, abs_tol: float = 1e-9) -> None:
            if key not in m:
                c.add(f"metrics.json: key {key} missing")
                return
            got = m[key]
            if want is None or got is None:
                if (want is None) != (got is None):
                    c.add(f"metrics.json {key} is {got} but the requests table gives {want}")
                return
            try:
                same = abs(float(got) - float(want)) <= abs_tol + rel * abs(float(want))
            except (TypeError, ValueError):
                same = False
            if not same:
                c.add(f"metrics.json {key} is {got} but the requests table gives {want}")

        expect("n_requests", n, 0, 0)
        expect("n_served", n_served, 0, 0)
        expect("n_rejected", n - n_served, 0, 0)
        expect("service_rate_pct", 100.0 * n_served / n if n else 0.0)
        mean = lambda x: float(np.mean(x[s])) if n_served else None
        expect("t_wait_s", mean(self.ptime - self.rtime))
        expect("t_extra_s", mean(self.dtime - self.ptime - self.direct), abs_tol=1e-6)
        expect("t_total_s", mean(self.dtime - self.rtime - self.direct), abs_tol=1e-6)
        expect("w_pick_m", mean(self.walk_p), abs_tol=1e-6)
        expect("w_drop_m", mean(self.walk_d), abs_tol=1e-6)
        expect("vmt_total_mi", float(np.nansum(self.vcols["distance_m"])) / METRES_PER_MILE)
        if "rejected_by_reason" in m:
            want = pd.Series(self.reason[~s]).dropna().value_counts()
            want = {str(k): int(v) for k, v in want.items()}
            got = m["rejected_by_reason"]
            if not isinstance(got, dict) or {str(k): v for k, v in got.items()} != want:
                c.add(f"metrics.json rejected_by_reason is {got} but the requests table gives {want}")
