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

from starsplus._jitcache import njit
from starsplus.config import ScenarioConfig
from starsplus.dispatch.batch import R_NOT_MATCHED, BatchDispatcher
from starsplus.dispatch.candidates import find_candidates
from starsplus.dispatch.greedy import R_CAPACITY, R_INFEASIBLE, R_NO_RANGE
from starsplus.dispatch.ilp.assign import solve_assignment
from starsplus.dispatch.ilp.reassign import (
    find_keys,
    plan_durations,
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
    unpack,
)
from starsplus.dispatch.ilp.travel import apply_route, trip_route, workspace
from starsplus.dispatch.protocol import SimState
from starsplus.model.fleet import advance_all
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
def apply_trips(f, rq, rq_origin, rq_dest, rq_fixed, keys, vehicles, reqs, t_dec, t_total, walk_speed, mp_indptr,
                mp_nodes, mp_dist, insertion, time_to, budget, max_set, chain, stats):
    """Give each chosen trip (packed key of batch-local requests) to its vehicle; returns how many failed.

    The route is recomputed as the RTV graph computed it: the full search, or (``chain``) the same
    insertion steps, each applied to the vehicle before the next; ``rq_origin``, ``rq_dest`` and
    ``rq_fixed`` as the RTV graph had them (:func:`starsplus.dispatch.ilp.travel.build_stops`).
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
                                   f.s_req, f.s_pass, f.s_earliest, f.s_latest, v, 0, part, part.shape[0], rq_origin,
                                   rq_dest, rq.pas, rq.latest_pickup, rq.time, rq_fixed, t_dec, t_total, walk_speed,
                                   mp_indptr, mp_nodes, mp_dist, mode, time_to, budget, 0, ws)
            if dur == np.inf:
                failed += 1  # cannot happen: the RTV graph evaluated the same route on the same state
                break
            apply_route(f, rq, v, part, part.shape[0], t_dec, t_total, ws, time_to)
            stats[ST_SERVED] += part.shape[0]
    return failed


# cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass, s_earliest, s_latest
_FleetArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                     np.ndarray, np.ndarray, np.ndarray, np.ndarray]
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
        self.reassign = cfg.ilp.reassign
        self.route_cost = cfg.ilp.cost == "route"
        self._ends: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # per request, made on first use

    def _prefilter(self, sim, reqs, t_dec, cand_ptr, cand_veh, req_idx, fleet_arrays, rq_arrays):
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
        origin, dest, pas, _, time_s, fixed = rq_arrays
        rv_costs(*fleet_arrays, reqs, cand_ptr, cand_veh, origin, dest, pas, latest, time_s, fixed, t_dec,  # type: ignore[call-arg]
                 float(sim.params[P_MAX_TOTAL]) * flex, float(sim.params[P_WALK_SPEED]), *self._points,
                 self.insertion, sim.time_to, self.ilp.search_budget, 1, cost)
        keep = _top_n(req_idx, cand_veh, cost, self.ilp.rv_vehicles)
        req_idx = req_idx[keep]
        cand_ptr = np.searchsorted(req_idx, np.arange(reqs.size + 1)).astype(np.int64)
        return cand_ptr, cand_veh[keep], req_idx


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

    def _candidates(self, sim: SimState, reqs: np.ndarray, t_dec: float, t_grid: float,
                    stats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate vehicles of ``reqs`` (CSR pointer, vehicles); rejects the requests without any."""
        f, p, g, mp = sim.fleet, sim.params, sim.grid, sim.meeting_points
        cand_ptr = np.zeros(reqs.size + 1, np.int64)
        cand_veh = np.empty(reqs.size * f.cap.shape[0], np.int32)
        collect_candidates(f, sim.rq, sim.time_to, sim.next_hop_to, g.start, g.items, g.geom, sim.node_x, sim.node_y,
                           reqs, t_dec, t_grid, float(p[P_VMAX]), float(p[P_WALK]), stats, self.prune, sim.cand,
                           mp.indptr, mp.nodes, cand_ptr, cand_veh)
        return cand_ptr, cand_veh[: cand_ptr[-1]]

    @staticmethod
    def _taken_off(f, n_req: int, olds: np.ndarray, homes: np.ndarray) -> _FleetArrays:
        """The fleet arrays the RV / RTV graphs see: the stops of ``olds`` taken off (copies)."""
        n_stops, node, kind, req, pas, early, late = (f.n_stops, f.s_node, f.s_kind, f.s_req, f.s_pass,
                                                       f.s_earliest, f.s_latest)
        if olds.size:
            n_stops, node, kind, req, pas, early, late = (a.copy() for a in (n_stops, node, kind, req, pas, early,
                                                                              late))
            is_old = np.zeros(n_req, np.bool_)
            is_old[olds] = True
            take_off(n_stops, node, kind, req, pas, early, late, np.unique(homes), is_old)
        return f.cap, f.loc, f.t_loc, n_stops, f.onboard, f.arrived, node, kind, req, pas, early, late

    def _fallbacks(self, f, fleet_arrays, t_dec, time_to, olds, homes, n_new, vehicles, out_key, out_n, keys, added,
                   edge_vehicle):
        """Each vehicle with re-assignable requests keeps its current plan as an RTV edge: the search's
        edge for that trip when it found one as good, else the plan itself (``restore``: applied by
        leaving the vehicle's list as it is). Returns the vehicles, edges, restore flags and each
        batch request's required (fallback) edge, -1 for a new request."""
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
        plan_durations(f.loc, f.t_loc, f.n_stops, f.s_node, f.s_kind, f.s_earliest, hv, t_dec, time_to, full)
        plan_durations(f.loc, f.t_loc, fleet_arrays[3], fleet_arrays[6], fleet_arrays[7], fleet_arrays[10], hv,
                       t_dec, time_to, red)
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
        t_total, walk_speed = float(p[P_MAX_TOTAL]), float(p[P_WALK_SPEED])
        max_set = max(1, int(np.max(np.diff(mp.indptr))))
        cand_ptr, cand_veh = self._candidates(sim, new, t_dec, t_grid, sim.stats)
        if olds.size:  # their candidates too, neither counted nor rejected: they keep their vehicle at worst
            status, reason = rq.status[olds].copy(), rq.reason[olds].copy()
            ptr2, veh2 = self._candidates(sim, olds, t_dec, t_grid, np.zeros_like(sim.stats))
            rq.status[olds], rq.reason[olds] = status, reason
            cand_ptr = np.concatenate([cand_ptr, cand_ptr[-1] + ptr2[1:]])
            cand_veh = np.concatenate([cand_veh, veh2])
        fleet_arrays = self._taken_off(f, rq.time.shape[0], olds, homes)
        origin, dest, fixed = self._request_ends(rq, olds)
        rq_arrays = (origin, dest, rq.pas, rq.latest_pickup, rq.time, fixed)
        common = (t_dec, t_total, walk_speed, mp.indptr, mp.nodes, mp.dist_m)
        t_cand = time.perf_counter()
        # RV graph
        req_idx = np.repeat(np.arange(reqs.size), np.diff(cand_ptr))
        if cfg.rv_prefilter and max_set > 1:
            cand_ptr, cand_veh, req_idx = self._prefilter(sim, reqs, t_dec, cand_ptr, cand_veh, req_idx, fleet_arrays,
                                                          rq_arrays)
        cost = np.empty(cand_veh.size)
        rv_costs(*fleet_arrays, reqs, cand_ptr, cand_veh, *rq_arrays, *common, self.insertion, sim.time_to,
                 cfg.search_budget, max_set, cost)
        keep = _top_n(req_idx, cand_veh, cost, cfg.rv_vehicles)
        rv_req, rv_veh, rv_cost = req_idx[keep], cand_veh[keep].astype(np.int64), cost[keep]
        t_rv = time.perf_counter()
        # per vehicle its RV requests, ascending (the RTV graph's input; the RR pairs it reads)
        order = np.lexsort((rv_req, rv_veh))
        vehicles, first = np.unique(rv_veh[order], return_index=True)
        vr_ptr = np.append(first, order.size).astype(np.int64)
        # RR edges, for the pairs of requests that share an RV vehicle
        rr = np.zeros((reqs.size, reqs.size), dtype=np.bool_)
        if self.max_trip > 1 and reqs.size > 1:
            need = shared_vehicle_pairs(vr_ptr, rv_req[order], reqs.size)
            rr_edges(reqs, *rq_arrays, *common, sim.time_to, cfg.search_budget, int(f.cap.max()), max_set,
                     f.s_node.shape[1], sim.node_x, sim.node_y, float(p[P_VMAX]), float(p[P_WALK]), need, rr)
        t_rr = time.perf_counter()
        # RTV graph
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
        keys, added = out_key[mask], out_cost[mask]
        edge_vehicle = np.repeat(np.arange(vehicles.size), out_n)
        restore, required = np.zeros(keys.size, dtype=bool), None
        if olds.size:
            vehicles, keys, added, edge_vehicle, restore, required = self._fallbacks(
                f, fleet_arrays, t_dec, sim.time_to, olds, homes, n_new, vehicles, out_key, out_n, keys, added,
                edge_vehicle)
        vehicle_cost = None
        if self.route_cost:  # the paper's: a route's whole duration; a vehicle without a trip, its plan's
            vehicle_cost = np.empty(vehicles.size)
            plan_durations(f.loc, f.t_loc, fleet_arrays[3], fleet_arrays[6], fleet_arrays[7], fleet_arrays[10],
                           vehicles, t_dec, sim.time_to, vehicle_cost)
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
        apply = (f, rq, origin, dest, fixed)
        tail = (reqs, t_dec, t_total, walk_speed, mp.indptr, mp.nodes, mp.dist_m, self.insertion, sim.time_to,
                cfg.search_budget, max_set, self.chain, sim.stats)
        moved, fell_back = 0, False
        if olds.size == 0:
            failed = apply_trips(*apply, keys[chosen], vehicles[edge_vehicle[chosen]], *tail)
        else:
            snap = snapshot(f, rq, reqs, sim.stats)
            walks = rq.walk_pickup_m[olds].copy(), rq.walk_dropoff_m[olds].copy()
            before = rq.vehicle[olds].copy()
            kept = restore[chosen]  # these vehicles keep their plan as it is
            hv = np.unique(homes)
            left = hv[~np.isin(hv, vehicles[edge_vehicle[chosen[kept]]])]
            rq.status[olds[np.isin(homes, left)]] = RequestStatus.PENDING
            fa = fleet_arrays
            write_lists(f, left, fa[3], fa[6], fa[7], fa[8], fa[9], fa[10], fa[11], t_dec)
            go = chosen[~kept]
            failed = apply_trips(*apply, keys[go], vehicles[edge_vehicle[go]], *tail)
            settle_emptied(f, left)
            if (rq.status[olds] != RequestStatus.ASSIGNED).any():
                # cannot happen (the same routes, the same state as in the RTV graph), but if it did a
                # rider could be left without a vehicle: undo the batch's moves, each earlier request
                # stays where it was, and only the trips of vehicles that had none apply
                rollback(f, rq, sim.stats, snap)
                ok = ~np.isin(vehicles[edge_vehicle[chosen]], hv) & (trips[chosen] < n_new).all(axis=1)
                failed = apply_trips(*apply, keys[chosen[ok]], vehicles[edge_vehicle[chosen[ok]]], *tail)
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
            "reassign_fallback": int(fell_back), "candidates": int(cand_veh.size),
            "rv_edges": int(rv_req.size), "rr_edges": int(rr.sum() // 2), "rtv_edges": int(keys.size),
            "vehicles": int(vehicles.size), "truncated_vehicles": int(out_trunc.sum()),
            "assigned": int(np.count_nonzero((rq.status[new] == RequestStatus.ASSIGNED))),
            "apply_failed": int(failed),
            "ilp_status": res.status, "mip_gap": float(res.mip_gap), "mip_nodes": res.nodes, "lp_iterations": res.lp_iterations,
            "lp_s": res.lp_s, "mip_edges": res.mip_edges, "objective": float(res.objective),
            "candidates_s": t_cand - t_start, "rv_s": t_rv - t_cand, "rr_s": t_rr - t_rv, "rtv_s": t_rtv - t_rr,
            "ilp_s": t_ilp - t_rtv, "apply_s": t_end - t_ilp, "total_s": t_end - t_start,
        })
