"""The ILP baseline as a dispatcher (``dispatch.strategy = "ilp"``).

Per batch (the requests whose decision time falls in one interval of Δ seconds, decided at its
end, as for the batch dispatchers): candidate vehicles -> RV graph (best ``ilp.rv_vehicles`` per
request) -> RR edges -> RTV graph -> assignment ILP (HiGHS, warm-started from the greedy
assignment, node and iteration budgets) -> each chosen trip's route becomes its vehicle's stop list. Requests the
ILP leaves out are rejected (``not_matched``), or, with ``dispatch.batch_carry_over``, stay in the
pool and are retried in the next batches while their pickup window allows. The paper's
rebalancing LP is the rebalancer ``lp``.

Between batches, the framework of Alonso-Mora et al. 2017 that the paper builds on
(``ilp.reassign``, the default): the requests assigned earlier but not yet picked up join each
batch, their stops taken off their vehicle's list for the RV / RTV graphs; the ILP must assign
each again (new requests it may leave out at ``c_ko``) and keeps each such vehicle's current plan
as an edge (:mod:`~starsplus.dispatch.ilp.reassign`). A rider told where to go keeps her pickup
and dropoff points and her ready time; if applying the batch ever left one without a vehicle,
the batch's moves are undone and every earlier request stays where it was. With
``ilp.reassign = false`` earlier assignments stay fixed (``travel`` may still reorder them).

Cost (``ilp.cost``): ``route`` (the paper's) is a route's whole duration, a vehicle without a new
trip costing its plan's; ``added`` the time a trip adds to the vehicle's plan, clamped at 0. They
have the same optimum but where a reordered route beats the plan (see
:mod:`~starsplus.dispatch.ilp.assign`).

Every batch appends a record (counts, the time of each step, the ILP's status and gap) to
``batches``, which the run writes to ``batches.parquet``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from starsplus.config import ScenarioConfig
from starsplus.dispatch.batch import R_NOT_MATCHED, BatchDispatcher
from starsplus.dispatch.candidates import Reach, Roads
from starsplus.dispatch.greedy import R_INFEASIBLE
from starsplus.dispatch.ilp.assign import solve_assignment
from starsplus.dispatch.ilp.batch_ends import apply_trips, collect_candidates
from starsplus.dispatch.ilp.bundles import (
    Candidates,
    Requests,
    RtvTrips,
    RvGraph,
    TravelRules,
    TripSearch,
)
from starsplus.dispatch.ilp.reassign import (
    find_keys,
    plan_costs,
    reassignable,
    rollback,
    settle_emptied,
    snapshot,
    take_off,
    write_lists,
)
from starsplus.dispatch.ilp.rtv import (
    MAX_TRIP,
    rr_edges,
    rtv_trips,
    rv_costs,
    shared_vehicle_pairs,
)
from starsplus.dispatch.plans import Stops, fleet_stops
from starsplus.dispatch.meeting import Points
from starsplus.dispatch.protocol import SimState
from starsplus.model.fleet import advance_all
from starsplus.model.layouts import (
    P_MAX_TOTAL,
    P_VMAX,
    P_WALK,
    P_WALK_SPEED,
    ST_INFEASIBLE,
    ST_SERVED,
    RequestStatus,
)

# the Stops fields that taking the re-assignable requests off changes (copies)
_TAKEN_OFF = ("n_stops", "s_node", "s_kind", "s_req", "s_pass", "s_earliest", "s_latest")
_MAX_BATCH = 0xFFFF - 1  # requests a batch may hold: trip keys pack batch indices + 1 in 16 bits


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



#: what stands for the oracle in :func:`flat_roads` (never read)
_NO_ORACLE = np.zeros((0, 0), np.float32)


def flat_roads(roads: Roads) -> Roads:
    """``roads`` without its oracle, for the parallel kernels, which take the oracle apart: a
    parallel loop takes no NamedTuple nested in another (the cover cache is one)."""
    return Roads(_NO_ORACLE, _NO_ORACLE, roads.node_x, roads.node_y)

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
        self._points: Points | None = None  # RP's sets, made on first use
        self.reassign = cfg.ilp.reassign
        self.route_cost = cfg.ilp.cost in ("route", "delay")  # a vehicle without a trip costs its plan's
        self.delay_cost = cfg.ilp.cost == "delay"
        self._ends: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # per request, made on first use

    def _prefilter(self, sim: SimState, reqs: np.ndarray, cands: Candidates, req_idx: np.ndarray, plans: Stops,
                   requests: Requests, roads: Roads, rules: TravelRules) -> tuple[Candidates, np.ndarray]:
        """The paper's RV heuristic for RPMP: rank the candidates by ``travel`` without meeting points
        under T_wait and T_total relaxed by ``ilp.flexibility``; keep the best ``ilp.rv_vehicles``
        per request for the meeting-point evaluation."""
        rq, flex, n = sim.rq, 1.0 + self.ilp.flexibility, sim.node_x.shape[0]
        if self._points is None:  # every node its own only point: RP
            self._points = Points(np.arange(n + 1, dtype=np.int64), np.arange(n, dtype=np.int32), np.zeros(n))
        latest = rq.latest_pickup.copy()
        latest[reqs] = rq.time[reqs] + (rq.latest_pickup[reqs] - rq.time[reqs]) * flex
        cost = np.empty(cands.vehicle.size)
        rv_costs(plans, reqs, cands, requests._replace(latest_pickup=latest), flat_roads(roads), roads.time_to,
                 self._points,
                 rules._replace(t_total=rules.t_total * flex), self.insertion, 1, cost)
        keep = _top_n(req_idx, cands.vehicle, cost, self.ilp.rv_vehicles)
        req_idx = req_idx[keep]
        cand_ptr = np.searchsorted(req_idx, np.arange(reqs.size + 1)).astype(np.int64)
        return Candidates(cand_ptr, cands.vehicle[keep]), req_idx

    def _reassignable(self, sim: SimState, t_dec: float, n_new: int) -> tuple[np.ndarray, np.ndarray]:
        """With ``ilp.reassign``: the requests assigned earlier and not yet picked up that this batch
        may move (:mod:`~starsplus.dispatch.ilp.reassign`), and their vehicles, grouped by vehicle."""
        empty = np.zeros(0, np.int64)
        if not self.reassign:
            return empty, empty
        f = sim.fleet
        # every vehicle as it is at the decision time (the candidates are brought there anyway):
        # what was picked up by then is no longer re-assignable
        advance_all(f, sim.rq, sim.time_to, sim.next_hop_to, t_dec)
        out_req = np.empty(f.s_node.size, np.int64)
        out_home = np.empty(f.s_node.size, np.int64)
        k = reassignable(f, MAX_TRIP, out_req, out_home)
        if n_new + k > _MAX_BATCH:  # the packed trip keys hold 16-bit batch indices: keep them fixed
            return empty, empty
        return out_req[:k], out_home[:k]

    def _request_ends(self, rq, olds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per request the origin, destination and fixed ready time the kernels see: a re-assigned
        request's are the points she was told and her ready time (reset by :meth:`_reset_ends`)."""
        if self._ends is None:
            self._ends = (rq.origin.copy(), rq.dest.copy(), np.full(rq.time.shape[0], np.nan))
        origin, dest, fixed = self._ends
        origin[olds], dest[olds], fixed[olds] = rq.pickup_node[olds], rq.dropoff_node[olds], rq.ready[olds]
        return origin, dest, fixed

    def _reset_ends(self, rq, olds: np.ndarray) -> None:
        assert self._ends is not None
        origin, dest, fixed = self._ends
        origin[olds], dest[olds], fixed[olds] = rq.origin[olds], rq.dest[olds], np.nan

    def _candidates(self, sim: SimState, reqs: np.ndarray, t_dec: float, roads: Roads, points: Points, reach: Reach,
                    stats: np.ndarray) -> Candidates:
        """Candidate vehicles of ``reqs`` (CSR); rejects the requests without any."""
        cand_ptr = np.zeros(reqs.size + 1, np.int64)
        cand_veh = np.empty(reqs.size * sim.fleet.cap.shape[0], np.int32)
        collect_candidates(sim.fleet, sim.rq, roads, sim.grid, points, reach, reqs, t_dec, stats, sim.cand,
                           Candidates(cand_ptr, cand_veh))
        return Candidates(cand_ptr, cand_veh[: cand_ptr[-1]])

    @staticmethod
    def _taken_off(f, n_req: int, olds: np.ndarray, homes: np.ndarray) -> Stops:
        """The vehicles' stop lists the RV / RTV graphs see: the stops of ``olds`` taken off (copies)."""
        plans = fleet_stops(f)
        if olds.size:
            plans = plans._replace(**{name: getattr(plans, name).copy() for name in _TAKEN_OFF})
            is_old = np.zeros(n_req, np.bool_)
            is_old[olds] = True
            take_off(plans, np.unique(homes), is_old)
        return plans

    def _fallbacks(self, f, plans, t_dec, time_to, olds, homes, n_new, vehicles, out_key, out_n, keys, added,
                   edge_vehicle, t_total):
        """Each vehicle with re-assignable requests keeps its current plan as an RTV edge: the search's
        edge for that trip when it found one as good, else the plan itself (``restore``: applied by
        leaving the vehicle's list as it is). Returns the vehicles, edges, restore flags and each
        batch request's required (fallback) edge, -1 for a new request. ``t_total`` as
        :func:`~starsplus.dispatch.ilp.reassign.plan_costs` (negative: durations)."""
        hv, first = np.unique(homes, return_index=True)
        group = np.repeat(np.arange(hv.size), np.diff(np.append(first, homes.size)))
        slot = np.arange(homes.size) - first[group]
        local = (n_new + np.arange(homes.size) + 1).astype(np.int64)  # a trip key's members: index + 1
        hkeys = np.bitwise_or.reduceat(local << (16 * (MAX_TRIP - 1 - slot)).astype(np.int64), first)
        present = np.zeros(hv.size, dtype=bool)
        pos = np.zeros(hv.size, np.int64)
        if vehicles.size:  # ascending (np.unique)
            pos = np.minimum(np.searchsorted(vehicles, hv), vehicles.size - 1)
            present = vehicles[pos] == hv
        rows = np.where(present, pos, -1).astype(np.int64)
        found = np.empty(hv.size, np.int64)
        find_keys(out_key, out_n, rows, hkeys, found)
        # the plan's added time over the list without its requests (>= 0: taking stops off never delays)
        full, red = np.empty(hv.size), np.empty(hv.size)
        plan_costs(fleet_stops(f), hv, t_dec, time_to, t_total, full)
        plan_costs(plans, hv, t_dec, time_to, t_total, red)
        current = np.maximum(full - red, 0.0)
        offset = np.concatenate([[0], np.cumsum(out_n)[:-1]]).astype(np.int64)
        edge = np.where(found >= 0, offset[np.maximum(rows, 0)] + found, -1)
        restore = np.zeros(keys.size, dtype=bool)
        worse = np.zeros(hv.size, dtype=bool)
        worse[edge >= 0] = added[edge[edge >= 0]] > current[edge >= 0] + 1e-9
        added = added.copy()
        added[edge[worse]], restore[edge[worse]] = current[worse], True
        miss = edge < 0
        n_absent = int((~present).sum())
        rows[~present] = vehicles.size + np.arange(n_absent)
        vehicles = np.concatenate([vehicles, hv[~present]])
        edge[miss] = keys.size + np.arange(int(miss.sum()))
        keys = np.concatenate([keys, hkeys[miss]])
        added = np.concatenate([added, current[miss]])
        restore = np.concatenate([restore, np.ones(int(miss.sum()), dtype=bool)])
        edge_vehicle = np.concatenate([edge_vehicle, rows[miss]])
        required = np.full(n_new + olds.size, -1, np.int64)
        required[n_new:] = edge[group]
        return vehicles, keys, added, edge_vehicle, restore, required

    def dispatch_window(self, sim: SimState, lo: int, hi: int, t_grid: float) -> None:
        """One batch, decided at ``t_grid + interval_s`` (seconds): candidates, RV graph, RR edges, RTV
        trips, then the assignment ILP; the chosen trips are applied, the rest rejected (or carried over),
        and a record of the batch is kept in :attr:`batches`. With ``ilp.reassign`` the requests
        assigned earlier and not yet picked up are decided again with the batch's.
        """
        t_start = time.perf_counter()
        cfg = self.ilp
        new = np.concatenate([self.carried, np.arange(lo, hi, dtype=np.int64)])
        t_dec = t_grid + self.dt
        f, rq, mp, p = sim.fleet, sim.rq, sim.meeting_points, sim.params
        olds, homes = self._reassignable(sim, t_dec, new.size)
        reqs = np.concatenate([new, olds])
        n_new = new.size
        max_set = max(1, int(np.max(np.diff(mp.indptr))))
        roads = Roads(sim.time_to, sim.next_hop_to, sim.node_x, sim.node_y)
        points = Points(mp.indptr, mp.nodes, mp.dist_m)
        reach = Reach(self.prune, t_grid, float(p[P_VMAX]), float(p[P_WALK]))
        rules = TravelRules(t_dec, float(p[P_MAX_TOTAL]), float(p[P_WALK_SPEED]), cfg.search_budget, self.delay_cost)
        plan_t_total = rules.t_total if self.delay_cost else -1.0  # plan_costs: delays, or durations
        search = TripSearch(self.insertion, max_set, self.max_trip, cfg.max_calls_per_vehicle, self.chain)
        cands = self._candidates(sim, new, t_dec, roads, points, reach, sim.stats)
        if olds.size:  # their candidates too, neither counted nor rejected: they keep their vehicle at worst
            status, reason = rq.status[olds].copy(), rq.reason[olds].copy()
            cands_old = self._candidates(sim, olds, t_dec, roads, points, reach, np.zeros_like(sim.stats))
            rq.status[olds], rq.reason[olds] = status, reason
            cands = Candidates(np.concatenate([cands.ptr, cands.ptr[-1] + cands_old.ptr[1:]]),
                               np.concatenate([cands.vehicle, cands_old.vehicle]))
        plans = self._taken_off(f, rq.time.shape[0], olds, homes)
        origin, dest, fixed = self._request_ends(rq, olds)
        requests = Requests(origin, dest, rq.pas, rq.latest_pickup, rq.time, fixed)
        t_cand = time.perf_counter()
        # RV graph
        req_idx = np.repeat(np.arange(reqs.size), np.diff(cands.ptr))
        if cfg.rv_prefilter and max_set > 1:
            cands, req_idx = self._prefilter(sim, reqs, cands, req_idx, plans, requests, roads, rules)
        cost = np.empty(cands.vehicle.size)
        rv_costs(plans, reqs, cands, requests, flat_roads(roads), roads.time_to, points, rules, self.insertion, max_set,
                 cost)
        keep = _top_n(req_idx, cands.vehicle, cost, cfg.rv_vehicles)
        rv_req, rv_veh, rv_cost = req_idx[keep], cands.vehicle[keep].astype(np.int64), cost[keep]
        t_rv = time.perf_counter()
        # per vehicle its RV requests, ascending (the RTV graph's input; the RR pairs it reads)
        order = np.lexsort((rv_req, rv_veh))
        vehicles, first = np.unique(rv_veh[order], return_index=True)
        rv = RvGraph(vehicles, np.append(first, order.size).astype(np.int64), rv_req[order], rv_cost[order])
        # RR edges, for the pairs of requests that share an RV vehicle
        rr_graph = np.zeros((reqs.size, reqs.size), dtype=np.bool_)
        if self.max_trip > 1 and reqs.size > 1:
            need = shared_vehicle_pairs(rv, reqs.size)
            rr_edges(reqs, requests, flat_roads(roads), roads.time_to, points, rules, reach, int(f.cap.max()), max_set, f.s_node.shape[1], need,
                     rr_graph)
        t_rr = time.perf_counter()
        # RTV graph
        slab = cfg.max_trips_per_vehicle
        rtv = RtvTrips(np.zeros((vehicles.size, slab), np.int64), np.zeros((vehicles.size, slab)),
                       np.zeros(vehicles.size, np.int64), np.zeros(vehicles.size, np.bool_))
        if vehicles.size:
            rtv_trips(plans, rv, rr_graph, reqs, requests, flat_roads(roads), roads.time_to, points, rules, search,
                      rtv)
        mask = np.arange(slab)[None, :] < rtv.n[:, None]
        keys, added = rtv.key[mask], rtv.cost[mask]
        edge_vehicle = np.repeat(np.arange(vehicles.size), rtv.n)
        restore, required = np.zeros(keys.size, dtype=bool), None
        if olds.size:
            vehicles, keys, added, edge_vehicle, restore, required = self._fallbacks(
                f, plans, t_dec, sim.time_to, olds, homes, n_new, vehicles, rtv.key, rtv.n, keys, added,
                edge_vehicle, plan_t_total)
        vehicle_cost = None
        if self.route_cost:  # the paper's: a route's whole duration; a vehicle without a trip, its plan's
            vehicle_cost = np.empty(vehicles.size)
            plan_costs(plans, vehicles, t_dec, sim.time_to, plan_t_total, vehicle_cost)
            edge_cost = np.maximum(added + vehicle_cost[edge_vehicle], 0.0)
        else:  # a reordered route can beat the vehicle's current plan: such a trip costs 0, not less
            edge_cost = np.maximum(added, 0.0)
        trips = np.full((keys.size, MAX_TRIP), -1, np.int64)
        for i in range(MAX_TRIP):
            m = (keys >> np.int64(16 * (MAX_TRIP - 1 - i))) & 0xFFFF
            trips[:, i] = np.where(m > 0, m - 1, -1)
        t_rtv = time.perf_counter()
        # assignment ILP. With re-assignment the busiest batches have 100k-400k RTV edges, whose root
        # HiGHS cannot finish in a window's time: the ILP is then solved on the edges of small LP
        # reduced cost only (at 1x the LP is within 0.6 % of the ILP; at 3.5x it is far from integral
        # and the window is a heuristic, measured in docs/benchmarks.md). The first batch of such a
        # run (nothing to re-assign yet) too: at 3.5x it has 112k edges, 40 s to optimality
        window = cfg.reduced_cost_window_s if self.reassign and keys.size > cfg.reduced_cost_window_edges else None
        res = solve_assignment(trips, edge_vehicle, edge_cost, reqs.size, vehicles.size,
                               ignore_penalty=cfg.ignore_penalty_s, time_limit_s=cfg.time_limit_s,
                               node_limit=cfg.node_limit, lp_iteration_limit=cfg.lp_iteration_limit,
                               mip_rel_gap=cfg.mip_rel_gap, vehicle_cost=vehicle_cost, required_edge=required,
                               reduced_cost_window=window)
        t_ilp = time.perf_counter()
        chosen = res.chosen

        def apply(edges: np.ndarray) -> int:  # the chosen trips ``edges`` to their vehicles; how many failed
            return apply_trips(f, rq, requests, keys[edges], vehicles[edge_vehicle[edges]], reqs, roads, points, rules,
                               search, sim.stats)

        moved, fell_back = 0, False
        if olds.size == 0:
            failed = apply(chosen)
        else:
            snap = snapshot(f, rq, reqs, sim.stats)
            walks = rq.walk_pickup_m[olds].copy(), rq.walk_dropoff_m[olds].copy()
            before = rq.vehicle[olds].copy()
            kept = restore[chosen]  # these vehicles keep their plan as it is
            hv = np.unique(homes)
            left = hv[~np.isin(hv, vehicles[edge_vehicle[chosen[kept]]])]
            rq.status[olds[np.isin(homes, left)]] = RequestStatus.PENDING
            write_lists(f, left, plans, t_dec)
            go = chosen[~kept]
            failed = apply(go)
            settle_emptied(f, left)
            if (rq.status[olds] != RequestStatus.ASSIGNED).any():
                # cannot happen (the same routes, the same state as in the RTV graph), but if it did a
                # rider could be left without a vehicle: undo the batch's moves, each earlier request
                # stays where it was, and only the trips of vehicles that had none apply
                rollback(f, rq, sim.stats, snap)
                ok = ~np.isin(vehicles[edge_vehicle[chosen]], hv) & (trips[chosen] < n_new).all(axis=1)
                failed = apply(chosen[ok])
                fell_back = True
            else:
                rq.walk_pickup_m[olds], rq.walk_dropoff_m[olds] = walks  # her walks are the ones she was told
                sim.stats[ST_SERVED] -= int((trips[go] >= n_new).sum())  # served once, when first assigned
                moved = int((rq.vehicle[olds] != before).sum())
        self._reset_ends(rq, olds)
        # what was left: candidates but no feasible vehicle, or a feasible vehicle but not chosen
        has_rv = np.zeros(reqs.size, dtype=bool)
        has_rv[rv_req] = True
        has_rv = has_rv[:n_new]
        pending = rq.status[new] == RequestStatus.PENDING
        infeasible = new[pending & ~has_rv]
        rq.status[infeasible], rq.reason[infeasible] = RequestStatus.REJECTED, R_INFEASIBLE
        sim.stats[ST_INFEASIBLE] += infeasible.size
        unmatched = new[pending & has_rv & (rq.status[new] == RequestStatus.PENDING)]
        rq.status[unmatched], rq.reason[unmatched] = RequestStatus.REJECTED, R_NOT_MATCHED
        if self.carry_over:
            self._carry(rq, new, t_dec + self.dt)
        t_end = time.perf_counter()
        self.iterations.append(t_end - t_start)
        self.batches.append({
            "t_decision_s": t_dec, "requests": int(n_new), "reassignable": int(olds.size), "moved": moved,
            "reassign_fallback": int(fell_back), "candidates": int(cands.vehicle.size),
            "rv_edges": int(rv_req.size), "rr_edges": int(rr_graph.sum() // 2), "rtv_edges": int(keys.size),
            "vehicles": int(vehicles.size), "truncated_vehicles": int(rtv.truncated.sum()),
            "assigned": int(np.count_nonzero(rq.status[new] == RequestStatus.ASSIGNED)),
            "apply_failed": int(failed),
            "ilp_status": res.status, "mip_gap": float(res.mip_gap), "mip_nodes": res.nodes, "lp_iterations": res.lp_iterations,
            "lp_s": res.lp_s, "mip_edges": res.mip_edges, "objective": float(res.objective),
            "candidates_s": t_cand - t_start, "rv_s": t_rv - t_cand, "rr_s": t_rr - t_rv, "rtv_s": t_rtv - t_rr,
            "ilp_s": t_ilp - t_rtv, "apply_s": t_end - t_ilp, "total_s": t_end - t_start,
        })
