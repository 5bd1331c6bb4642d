"""The ILP baseline as a dispatcher (``dispatch.strategy = "ilp"``).

Per batch (the requests whose decision time falls in one interval of Δ seconds, decided at its
end, as for the batch dispatchers): candidate vehicles -> RV graph (best ``ilp.rv_vehicles`` per
request) -> RR edges -> RTV graph -> assignment ILP (HiGHS, warm-started from the greedy
assignment, time limit) -> each chosen trip's route becomes its vehicle's stop list. Requests the
ILP leaves out are rejected (``not_matched``), or carried to the next batch with
``dispatch.batch_carry_over``. The paper's rebalancing LP is the rebalancer ``lp``.

Choice (documented in the README): requests assigned in earlier batches stay with their vehicle
(their riders were told where to walk); ``travel`` may reorder them. The paper's framework
(Alonso-Mora et al.) may also move a not-yet-picked-up request to another vehicle.

Every batch appends a record (counts, the time of each step, the ILP's status and gap) to
``batches``, which the run writes to ``batches.parquet``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from starsplus._jitcache import njit
from starsplus.config import ScenarioConfig
from starsplus.dispatch.batch import R_NOT_MATCHED, BatchDispatcher
from starsplus.dispatch.candidates import find_candidates
from starsplus.dispatch.greedy import R_CAPACITY, R_INFEASIBLE, R_NO_RANGE
from starsplus.dispatch.ilp.assign import solve_assignment
from starsplus.dispatch.ilp.rtv import MAX_TRIP, rr_edges, rtv_trips, rv_costs, unpack
from starsplus.dispatch.ilp.travel import apply_route, trip_route, workspace
from starsplus.dispatch.protocol import SimState
from starsplus.model.layouts import (
    P_MAX_TOTAL,
    P_VMAX,
    P_WALK,
    P_WALK_SPEED,
    REJECTED,
    ST_EVALUATED,
    ST_INFEASIBLE,
    ST_NO_RANGE,
    ST_REQUESTS,
    ST_SERVED,
    RequestStatus,
)


@njit(cache=True)
def collect_candidates(f, rq, time_to, next_hop_to, g_start, g_items, geom, node_x, node_y, reqs, t_dec, t_grid,
                       vmax, walk, stats, prune, cand, mp_indptr, mp_nodes, out_ptr, out_veh):
    """Candidate vehicles of each request (CSR ``out_ptr``/``out_veh``); rejects what has none."""
    max_cap = f.cap.max()
    k = 0
    out_ptr[0] = 0
    for i in range(reqs.shape[0]):
        r = reqs[i]
        stats[ST_REQUESTS] += 1
        if rq.pas[r] > max_cap:
            rq.status[r] = REJECTED
            rq.reason[r] = R_CAPACITY
        else:
            cnt = find_candidates(f, rq, time_to, next_hop_to, g_start, g_items, geom, node_x, node_y, rq.origin[r],
                                  t_dec, rq.latest_pickup[r], t_grid, vmax, walk, cand, stats, prune, mp_indptr,
                                  mp_nodes)
            if cnt == 0:
                rq.status[r] = REJECTED
                rq.reason[r] = R_NO_RANGE
                stats[ST_NO_RANGE] += 1
            for c in range(cnt):
                out_veh[k] = cand[c]
                k += 1
            stats[ST_EVALUATED] += cnt
        out_ptr[i + 1] = k


@njit(cache=True)
def apply_trips(f, rq, keys, vehicles, reqs, t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, insertion,
                time_to, budget, max_set, chain, stats):
    """Give each chosen trip (packed key of batch-local requests) to its vehicle; returns how many failed.

    The route is recomputed as the RTV graph computed it: the full search, or (``chain``) the same
    insertion steps, each applied to the vehicle before the next.
    """
    ws = workspace(f.s_node.shape[1], MAX_TRIP, max_set)
    members = np.empty(MAX_TRIP, np.int64)
    trip = np.empty(MAX_TRIP, np.int64)
    failed = 0
    for e in range(keys.shape[0]):
        k = unpack(keys[e], members)
        for q in range(k):
            trip[q] = reqs[members[q]]
        v = vehicles[e]
        steps = k if chain else 1
        for step in range(steps):
            part = trip[step:step + 1] if chain else trip[:k]
            mode = insertion if step == 0 else 1  # later chain steps keep the route so far in order
            dur, _, _ = trip_route(f.cap, f.loc, f.t_loc, f.n_stops, f.onboard, f.arrived, f.s_node, f.s_kind,
                                   f.s_req, f.s_pass, f.s_earliest, f.s_latest, v, 0, part, part.shape[0], rq.origin,
                                   rq.dest, rq.pas, rq.latest_pickup, rq.time, t_dec, t_total, walk_speed, mp_indptr,
                                   mp_nodes, mp_dist, mode, time_to, budget, 0, ws)
            if dur == np.inf:
                failed += 1  # cannot happen: the RTV graph evaluated the same route on the same state
                break
            apply_route(f, rq, v, part, part.shape[0], t_dec, t_total, ws, time_to)
            stats[ST_SERVED] += part.shape[0]
    return failed


def _top_n(req_idx: np.ndarray, veh: np.ndarray, cost: np.ndarray, n: int) -> np.ndarray:
    """Mask of the ``n`` cheapest feasible vehicles per request (ties to the lower vehicle id)."""
    ok = np.isfinite(cost)
    order = np.lexsort((veh, cost, req_idx))
    order = order[ok[order]]
    r_sorted = req_idx[order]
    first = np.searchsorted(r_sorted, r_sorted, side="left")
    rank = np.arange(order.size) - first
    keep = np.zeros(cost.size, dtype=bool)
    keep[order[rank < n]] = True
    return keep


class IlpDispatcher(BatchDispatcher):
    """RV graph -> RTV graph -> assignment ILP, per batch."""

    name = "ilp"

    def __init__(self, cfg: ScenarioConfig) -> None:
        super().__init__(cfg, weighted=True)
        self.ilp = cfg.ilp
        self.max_trip = min(cfg.ilp.max_trip_size, cfg.fleet.capacity, MAX_TRIP)
        self.insertion = 1 if cfg.ilp.travel == "insertion" else max(2, cfg.ilp.exhaustive_max_stops)
        self.batches: list[dict[str, Any]] = []
        walk = cfg.constraints.max_walk_m > 0
        self.chain = cfg.ilp.trip_search == "chain" or (cfg.ilp.trip_search == "auto" and walk)
        self._points: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # RP's sets, made on first use

    def _prefilter(self, sim, reqs, t_dec, cand_ptr, cand_veh, req_idx, fleet_arrays):
        """The paper's RV heuristic for RPMP: rank the candidates by ``travel`` without meeting points
        under T_wait and T_total relaxed by ``ilp.flexibility``; keep the best ``ilp.rv_vehicles``
        per request for the meeting-point evaluation."""
        rq, flex, n = sim.rq, 1.0 + self.ilp.flexibility, sim.node_x.shape[0]
        if self._points is None:  # every node its own only point: RP
            self._points = (np.arange(n + 1, dtype=np.int64), np.arange(n, dtype=np.int32), np.zeros(n))
        latest = rq.latest_pickup.copy()
        latest[reqs] = rq.time[reqs] + (rq.latest_pickup[reqs] - rq.time[reqs]) * flex
        cost = np.empty(cand_veh.size)
        # ignored: mypy cannot count the arguments after `*fleet_arrays` (of unknown length to it)
        # against the kernel's parameters (numba types @njit functions by ParamSpec)
        rv_costs(*fleet_arrays, reqs, cand_ptr, cand_veh, rq.origin, rq.dest, rq.pas, latest, rq.time, t_dec,  # type: ignore[call-arg]
                 float(sim.params[P_MAX_TOTAL]) * flex, float(sim.params[P_WALK_SPEED]), *self._points,
                 self.insertion, sim.time_to, self.ilp.search_budget, 1, cost)
        keep = _top_n(req_idx, cand_veh, cost, self.ilp.rv_vehicles)
        req_idx = req_idx[keep]
        cand_ptr = np.searchsorted(req_idx, np.arange(reqs.size + 1)).astype(np.int64)
        return cand_ptr, cand_veh[keep], req_idx

    def dispatch_window(self, sim: SimState, lo: int, hi: int, t_grid: float) -> None:
        """One batch, decided at ``t_grid + interval_s`` (seconds): candidates, RV graph, RR edges, RTV
        trips, then the assignment ILP; the chosen trips are applied, the rest rejected (or carried over),
        and a record of the batch is kept in :attr:`batches`.
        """
        t_start = time.perf_counter()
        cfg = self.ilp
        reqs = np.concatenate([self.carried, np.arange(lo, hi, dtype=np.int64)])
        t_dec = t_grid + self.dt
        f, rq, mp, g, p = sim.fleet, sim.rq, sim.meeting_points, sim.grid, sim.params
        t_total, walk_speed = float(p[P_MAX_TOTAL]), float(p[P_WALK_SPEED])
        max_set = max(1, int(np.max(np.diff(mp.indptr))))
        n_v = f.cap.shape[0]
        cand_ptr = np.zeros(reqs.size + 1, np.int64)
        cand_veh = np.empty(reqs.size * n_v, np.int32)
        collect_candidates(f, rq, sim.time_to, sim.next_hop_to, g.start, g.items, g.geom, sim.node_x, sim.node_y,
                           reqs, t_dec, t_grid, float(p[P_VMAX]), float(p[P_WALK]), sim.stats, self.prune, sim.cand,
                           mp.indptr, mp.nodes, cand_ptr, cand_veh)
        cand_veh = cand_veh[: cand_ptr[-1]]
        fleet_arrays = (f.cap, f.loc, f.t_loc, f.n_stops, f.onboard, f.arrived, f.s_node, f.s_kind, f.s_req,
                        f.s_pass, f.s_earliest, f.s_latest)
        rq_arrays = (rq.origin, rq.dest, rq.pas, rq.latest_pickup, rq.time)
        common = (t_dec, t_total, walk_speed, mp.indptr, mp.nodes, mp.dist_m)
        t_cand = time.perf_counter()
        # RV graph
        req_idx = np.repeat(np.arange(reqs.size), np.diff(cand_ptr))
        if cfg.rv_prefilter and max_set > 1:
            cand_ptr, cand_veh, req_idx = self._prefilter(sim, reqs, t_dec, cand_ptr, cand_veh, req_idx, fleet_arrays)
        cost = np.empty(cand_veh.size)
        rv_costs(*fleet_arrays, reqs, cand_ptr, cand_veh, *rq_arrays, *common, self.insertion, sim.time_to,
                 cfg.search_budget, max_set, cost)
        keep = _top_n(req_idx, cand_veh, cost, cfg.rv_vehicles)
        rv_req, rv_veh, rv_cost = req_idx[keep], cand_veh[keep].astype(np.int64), cost[keep]
        t_rv = time.perf_counter()
        # RR edges
        rr = np.zeros((reqs.size, reqs.size), dtype=np.bool_)
        if self.max_trip > 1 and reqs.size > 1:
            rr_edges(reqs, *rq_arrays, *common, sim.time_to, cfg.search_budget, int(f.cap.max()), max_set,
                     f.s_node.shape[1], rr)
        t_rr = time.perf_counter()
        # RTV graph: per vehicle its RV requests, ascending
        order = np.lexsort((rv_req, rv_veh))
        vehicles, first = np.unique(rv_veh[order], return_index=True)
        vr_ptr = np.append(first, order.size).astype(np.int64)
        slab = cfg.max_trips_per_vehicle
        out_key = np.zeros((vehicles.size, slab), np.int64)
        out_cost = np.zeros((vehicles.size, slab))
        out_n = np.zeros(vehicles.size, np.int64)
        out_trunc = np.zeros(vehicles.size, np.bool_)
        if vehicles.size:
            rtv_trips(*fleet_arrays, vehicles, vr_ptr, rv_req[order], rv_cost[order], rr, reqs, *rq_arrays, *common,
                      self.insertion, sim.time_to, cfg.search_budget, max_set, self.max_trip,
                      cfg.max_calls_per_vehicle, self.chain, out_key, out_cost, out_n, out_trunc)
        mask = np.arange(slab)[None, :] < out_n[:, None]
        # a reordered route can beat the vehicle's current plan: such a trip costs 0, not less
        keys, edge_cost = out_key[mask], np.maximum(out_cost[mask], 0.0)
        edge_vehicle = np.repeat(np.arange(vehicles.size), out_n)
        trips = np.full((keys.size, MAX_TRIP), -1, np.int64)
        for i in range(MAX_TRIP):
            m = (keys >> np.int64(16 * (MAX_TRIP - 1 - i))) & 0xFFFF
            trips[:, i] = np.where(m > 0, m - 1, -1)
        t_rtv = time.perf_counter()
        # assignment ILP
        res = solve_assignment(trips, edge_vehicle, edge_cost, reqs.size, vehicles.size,
                               ignore_penalty=cfg.ignore_penalty_s, time_limit_s=cfg.time_limit_s,
                               mip_rel_gap=cfg.mip_rel_gap)
        t_ilp = time.perf_counter()
        chosen = res.chosen
        failed = apply_trips(f, rq, keys[chosen], vehicles[edge_vehicle[chosen]], reqs, t_dec, t_total, walk_speed,
                             mp.indptr, mp.nodes, mp.dist_m, self.insertion, sim.time_to, cfg.search_budget, max_set,
                             self.chain, sim.stats)
        # what was left: candidates but no feasible vehicle, or a feasible vehicle but not chosen
        has_rv = np.zeros(reqs.size, dtype=bool)
        has_rv[rv_req] = True
        pending = rq.status[reqs] == RequestStatus.PENDING
        infeasible = reqs[pending & ~has_rv]
        rq.status[infeasible], rq.reason[infeasible] = RequestStatus.REJECTED, R_INFEASIBLE
        sim.stats[ST_INFEASIBLE] += infeasible.size
        unmatched = reqs[pending & has_rv & (rq.status[reqs] == RequestStatus.PENDING)]
        rq.status[unmatched], rq.reason[unmatched] = RequestStatus.REJECTED, R_NOT_MATCHED
        if self.carry_over:
            self._carry(rq, reqs, t_dec + self.dt)
        t_end = time.perf_counter()
        self.iterations.append(t_end - t_start)
        self.batches.append({
            "t_decision_s": t_dec, "requests": int(reqs.size), "candidates": int(cand_veh.size),
            "rv_edges": int(rv_req.size), "rr_edges": int(rr.sum() // 2), "rtv_edges": int(keys.size),
            "vehicles": int(vehicles.size), "truncated_vehicles": int(out_trunc.sum()),
            "assigned": int(np.count_nonzero(trips[chosen] >= 0)), "apply_failed": int(failed),
            "ilp_status": res.status, "mip_gap": float(res.mip_gap), "objective": float(res.objective),
            "candidates_s": t_cand - t_start, "rv_s": t_rv - t_cand, "rr_s": t_rr - t_rv, "rtv_s": t_rtv - t_rr,
            "ilp_s": t_ilp - t_rtv, "apply_s": t_end - t_ilp, "total_s": t_end - t_start,
        })
