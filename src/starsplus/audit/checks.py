"""The eight checks of the audit, each one method filling its :class:`~.report.Check`.

:class:`_Audit` runs them in the order of :data:`~.report.CHECK_NAMES` on the arrays of
:class:`~.arrays._RunArrays` (see the package docstring for what each check verifies).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from starsplus.audit.arrays import _RunArrays
from starsplus.audit.compare import (
    DIST_ABS,
    DIST_REL,
    METRES_PER_MILE,
    TIME_ABS,
    TIME_REL,
    _close,
    _g,
)
from starsplus.audit.paths import _pair_query
from starsplus.audit.read import STOP_KINDS
from starsplus.audit.report import (
    ACCOUNTING,
    CAPACITY,
    CHECK_NAMES,
    CONTINUITY,
    DISTANCES,
    METRICS,
    STOPS,
    TIME_WINDOWS,
    WALKING,
    Check,
)

# The messages that bind a loop variable as a default argument (``lambda i, name=name: ...``) carry
# ``# type: ignore[misc]``: mypy cannot infer a lambda with extra defaults as Callable[[int], str].


class _Audit(_RunArrays):
    """The arrays of one run directory and the checks on them."""

    def __init__(self, *args, **kwargs) -> None:
        """Same arguments as :class:`~.arrays._RunArrays`; adds one empty :class:`Check` per check name."""
        super().__init__(*args, **kwargs)
        self.checks = {name: Check(name) for name in CHECK_NAMES}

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
            c.flag(idx < 0, lambda i, name=name, ids=ids: f"{self._r(i)}: {name} {ids[i]} is not a network node")  # type: ignore[misc]
        fields = {"vehicle_id": self.rveh_ok, "pickup_node": self.p_ok, "dropoff_node": self.q_ok,
                  "pickup_time": np.isfinite(self.ptime), "dropoff_time": np.isfinite(self.dtime),
                  "walk_pickup_m": np.isfinite(self.walk_p), "walk_dropoff_m": np.isfinite(self.walk_d),
                  "wait_s": np.isfinite(self.wait_col), "extra_s": np.isfinite(self.extra_col),
                  "total_delay_s": np.isfinite(self.total_col)}
        for name, present in fields.items():
            c.flag(self.served & ~present, lambda i, name=name: f"{self._r(i)}: served but {name} is missing")  # type: ignore[misc]
            c.flag(rejected & present, lambda i, name=name: f"{self._r(i)}: rejected but has a {name}")  # type: ignore[misc]
        c.flag(self.served & np.isnan(self.direct), lambda i: f"{self._r(i)}: direct_time_s missing")
        for name, ok, idx, ids in (("pickup_node", self.p_ok, self.p, self.p_id),
                                   ("dropoff_node", self.q_ok, self.q, self.q_id)):
            c.flag(self.served & ok & (idx < 0),
                   lambda i, name=name, ids=ids: f"{self._r(i)}: {name} {ids[i]} is not a network node")  # type: ignore[misc]
        unknown = self.served & self.rveh_ok & (self.vindex.get_indexer(self.rveh) < 0)
        c.flag(unknown, lambda i: f"{self._r(i)}: vehicle_id {self.rveh[i]} is not in vehicles.parquet")
        c.flag(~self.vid_ok, lambda i: f"vehicles.parquet row {i}: vehicle_id missing")
        vdup = pd.Series(self.vid).duplicated().to_numpy()
        c.flag(vdup, lambda i: f"vehicle {self.vid[i]}: appears more than once in vehicles.parquet")

    def _limits_start(self) -> np.ndarray:
        """When each request's wait and total-delay limits start (s): its request time, or, with run.json's
        ``resolved.limits_from`` (a batch's limits from its decision), the decision time of the interval
        ``floor((t + compute_delay_s) / interval_s)`` it falls in, ``intervals`` interval ends later."""
        lf = self.limits.get("limits_from")
        if not lf:
            return self.rtime
        dt = lf["interval_s"]
        return (np.floor((self.rtime + lf["compute_delay_s"]) / dt) + lf["intervals"]) * dt

    def _from(self, start: np.ndarray, i: int) -> str:
        """The words a time-window message adds when the limits start after the request time."""
        return "" if start is self.rtime else f"from its batch's decision at {_g(start[i])} s "

    def check_time_windows(self) -> None:
        c = self.checks[TIME_WINDOWS]
        lim = self.limits
        s = self.served & np.isfinite(self.ptime) & np.isfinite(self.dtime) & np.isfinite(self.rtime)
        start = self._limits_start()
        with np.errstate(invalid="ignore"):
            wait = self.ptime - self.rtime
            c.flag(s & (wait < -1e-9), lambda i: f"{self._r(i)}: boards at {_g(self.ptime[i])} s, before its "
                                                f"request time {_g(self.rtime[i])} s")
            c.flag(s & (self.dtime < self.ptime - 1e-9),
                   lambda i: f"{self._r(i)}: dropped off at {_g(self.dtime[i])} s, before boarding at "
                             f"{_g(self.ptime[i])} s")
            c.flag(s & (self.ptime - start > lim["max_wait_s"] + 1e-6),
                   lambda i: f"{self._r(i)} (vehicle {self.rveh[i]}): wait {_g(self.ptime[i] - start[i])} s "
                             f"{self._from(start, i)}> max_wait_s {_g(lim['max_wait_s'])}")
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
            total = self.dtime - start - direct
            c.flag(s & known & (total > lim["max_total_delay_s"] + 1e-3),
                   lambda i: f"{self._r(i)} (vehicle {self.rveh[i]}): total delay {_g(total[i])} s "
                             f"{self._from(start, i)}> max_total_delay_s {_g(lim['max_total_delay_s'])}")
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

    def check_walking(self) -> None:
        c = self.checks[WALKING]
        lim = self.limits
        max_walk = lim["max_walk_m"]
        s = self.served
        with np.errstate(invalid="ignore"):
            for name, w in (("walk_pickup_m", self.walk_p), ("walk_dropoff_m", self.walk_d)):
                c.flag(s & (w < 0), lambda i, name=name, w=w: f"{self._r(i)}: {name} {_g(w[i])} is negative")  # type: ignore[misc]
                c.flag(s & (w > max_walk + 1e-6),
                       lambda i, name=name, w=w: f"{self._r(i)}: {name} {_g(w[i])} m > max_walk_m {_g(max_walk)}")  # type: ignore[misc]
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
                    dist, _ = _pair_query(self.net.walk, self.net.walk_n or self.net.n, a[rows], b[rows], lim_w,
                                          directed=False)
                    full = np.full(self.n_req, np.nan)
                    full[rows] = dist
                    bad = np.zeros(self.n_req, bool)
                    bad[rows] = ~_close(w[rows], dist, TIME_ABS, TIME_REL)
                    c.flag(bad, lambda i, name=name, w=w, full=full: (  # type: ignore[misc]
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
            c.flag(s & (counts != 1), lambda i, name=name, counts=counts: (  # type: ignore[misc]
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
            c.flag(bad, lambda i, name=name, got=got, want=want: (  # type: ignore[misc]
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
        if "day_h" in m and self.n_veh:  # the paper's occupancy and BPH over the demand's period
            if self.period_s is not None:  # run.json's: the window, or the hours the input's own times cover
                day_h = self.period_s / 3600.0
                if not day_h > 0:
                    c.add(f"run.json demand.period_s is {self.period_s}, not a positive number of seconds")
                    return
            else:  # run directories written before demand.period_s: the hours the request times span
                day_h = max(1.0, float(np.ceil(float(np.nanmax(self.rtime)) / 3600.0 - 1e-9))) if n else 1.0
            expect("day_h", day_h, 0, 0)
            rider_s = float(np.sum(((self.dtime - self.ptime) * self.pas)[s])) if n_served else 0.0
            expect("occ", rider_s / (self.n_veh * day_h * 3600.0), abs_tol=1e-9)
            expect("bph", n_served / self.n_veh / day_h)
        if "rejected_by_reason" in m:
            want = pd.Series(self.reason[~s]).dropna().value_counts()
            want = {str(k): int(v) for k, v in want.items()}
            got = m["rejected_by_reason"]
            if not isinstance(got, dict) or {str(k): v for k, v in got.items()} != want:
                c.add(f"metrics.json rejected_by_reason is {got} but the requests table gives {want}")
