"""The arrays of one run directory, prepared for the checks.

:class:`_RunArrays` holds the requests, vehicles and stops as NumPy arrays (stops sorted by
vehicle, then ``seq``; node ids mapped to network rows), names rows for messages, runs the one
Dijkstra pass for every leg and direct-ride time, and matches requests to their stop rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from starsplus.audit.compare import TIME_ABS, TIME_REL
from starsplus.audit.paths import _Graph, _pair_query
from starsplus.audit.read import VEHICLE_COLUMNS, _floats, _ints, _strings


class _RunArrays:
    """The arrays of one run directory (requests, vehicles, stops) and the shortest times on them."""

    def __init__(self, req_df, stops_df, veh_df, index: pd.Index, net: _Graph, limits: dict,
                 max_extra, n_demand: float, metrics: dict, met_path: Path, period_s: float | None = None) -> None:
        self.index, self.net, self.limits, self.max_extra = index, net, limits, max_extra
        self.n_demand, self.metrics, self.met_path = n_demand, metrics, met_path
        self.period_s = period_s  # run.json's demand.period_s: the demand's period (s), None before it existed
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

    # ---- requests <-> stops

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
