"""Batch dispatchers USTaRS+ and WSTaRS+ (paper, 'Batch Assignment').

Requests are grouped into the rebalancing intervals of Δ seconds (paper: 30 s) by decision time
(request time + C_run), and decided together at the end of their interval. Candidate
(request, vehicle) pairs come from the same candidate search and insertion / meeting-point
evaluation as the greedy dispatcher, each on the vehicle as it is at the decision time; then
requests and vehicles are matched one-to-one (at most one new request per vehicle per batch:
the paper's linear-assignment framing), so every chosen insertion stays valid.

* ``ustars+``: the most matches, a maximum bipartite matching. The paper gives its objective ("the
  number of matches") and its time ("O(|V|^2)"), not which of the many maximum matchings it
  takes; ``dispatch.matching`` names three readings: ``hopcroft-karp`` (scipy's, blind to cost:
  among equally many matches any vehicle may go to any request), ``nearest-first`` (augmenting
  paths, Kuhn's algorithm: each request, in request order, takes its cheapest free candidate, and
  when none is free moves an earlier request on to another of its own, cheapest first) and ``min-cost`` (the maximum matchings of least total insertion cost, by
  ``linear_sum_assignment``; WSTaRS+ is the same on the added driving time).
* ``wstars+``: the least total cost (scipy's ``linear_sum_assignment``); an infeasible pair
  costs more than any feasible one, so it also matches as many requests as it can. The cost is
  pluggable (``dispatch.batch_cost``): ``vmt`` (default, the paper: added driving time, a proxy
  of vehicle miles), ``route`` (the driving time of the pair's vehicle's whole route with the
  request: the other reading of "the vehicle miles driven" as an edge's weight, which prefers
  vehicles with short plans) or ``insertion`` (c1·δ + c2·t_hold).

When a batch is decided (``dispatch.batch_decision``): ``interval-end``, at the end of the interval
its requests fall in (on the vehicles as they are then), or ``next-interval``, at the end of the
next one (a batch is collected for Δ, then decided while the next is collected: every request waits
one interval more). The paper: "requests and potential matching vehicles are grouped into batching
windows of Δ time. Then, we assign vehicles to requests that optimizes a cost function".

Where the limits count from (``dispatch.batch_limits_from``): ``request``, T_wait and T_total from the
request time, as the paper defines t_wait ("computed as the difference between pickup time and
request time"), or ``decision``, from the time its first batch is decided (our reading of the paper's
batch rows, whose waits are 14-23 s longer than this module's with ``request``): a wait may then
exceed T_wait by up to Δ + C_run (2Δ + C_run with ``next-interval``); run.json's
``resolved.limits_from`` says so, and the audit checks the limits from there.

A request left without a vehicle is rejected (``not_matched`` when it had candidates), or, with
``dispatch.batch_carry_over``, carried to the next batch while its pickup window still allows
(``latest_pickup`` after the next decision time); it is retried there with the new batch, on the
vehicles as they are then, and rejected with the reason of its last try once the window closes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from starsplus._compile.ahead import is_cached
from starsplus._compile.cache import njit
from starsplus.config import ScenarioConfig
from starsplus.dispatch.candidates import Probe, Reach, Roads, probe_of, vehicles_in_reach
from starsplus.dispatch.greedy import (
    R_CAPACITY,
    R_INFEASIBLE,
    R_NO_RANGE,
    Options,
    apply_insertion,
    compile_apply_insertion,
    reject,
)
from starsplus.dispatch.ilp.reassign import plan_durations
from starsplus.dispatch.plans import Buffers, Riders, fleet_stops, stops_of
from starsplus.dispatch.meeting import (
    A_DROPOFF_BASE,
    A_LATEST_P,
    A_T_NOW,
    A_T_START_LB,
    Points,
    meeting_insertion,
    search_buffers,
)
from starsplus.dispatch.parked import (
    ParkedBound,
    fleet_index,
    heap_pop,
    heap_push,
    next_parked,
    open_visit,
    parked_bound,
)
from starsplus.dispatch.protocol import DispatcherBase, SimState
from starsplus.model.fleet import K_ROAM, Fleet, RequestState
from starsplus.model.layouts import (
    I64,
    P_C1,
    P_C2,
    P_INSERTION,
    P_MAX_EXTRA,
    P_MAX_TOTAL,
    P_VMAX,
    P_WALK,
    P_WALK_SPEED,
    ST_EVALUATED,
    ST_INFEASIBLE,
    ST_NO_RANGE,
    ST_REQUESTS,
    ST_SERVED,
    RequestStatus,
)
from starsplus.oracle.query import tt
from starsplus.types import RejectReason

R_NOT_MATCHED = int(RejectReason.NOT_MATCHED)


class Batch(NamedTuple):
    """The requests :func:`batch_pairs` evaluates together, and when."""

    reqs: np.ndarray  # int64, the requests (the interval's, and those carried over)
    t_dec: float  # s, when they are decided (the vehicles are brought up to it)
    t_grid: float  # s, when the interval starts (and its vehicle grid was built)
    keep: int  # the pairs a request keeps: its ``keep`` cheapest (and ties), or every one when 0



class Found(NamedTuple):
    """Where :func:`batch_pairs` writes the feasible (request, vehicle) pairs, one row each."""

    ids: np.ndarray  # int64 (rows, 6): request, vehicle, i, j, m_p, m_d
    costs: np.ndarray  # float64 (rows, 3): cost, walk_p (m), walk_d (m)


@njit(cache=True, inline="always")
def _cheapest(keys, items, n, keep, cost):
    """Add ``cost`` to the max-heap (of negated keys) of a request's ``keep`` cheapest costs; returns
    its size and the ``keep``-th cheapest so far (inf while fewer)."""
    n = heap_push(keys, items, n, -cost, 0)
    if n > keep:
        _, _, n = heap_pop(keys, items, n)
    return n, (-keys[0] if n == keep else np.inf)


@njit(cache=True)
def batch_pairs(f, rq, roads, index, points, batch, params, stats, cand, options, found):
    """The feasible (request, vehicle) pairs of the requests ``batch.reqs`` decided at ``batch.t_dec``.

    With ``batch.keep = 0`` every feasible pair (the vehicles of ``index.movers``, the whole
    fleet's grid then). With ``keep > 0`` a request keeps its pairs up to its ``keep``-th cheapest
    (and those tied with it): the movers are priced, then the parked vehicles best first
    (:func:`starsplus.dispatch.parked.next_parked`) until none left can cost the ``keep``-th cheapest
    so far or less, so the pairs kept do not depend on the order of the visit. With ``keep`` the
    batch's size no optimal matching uses a pair left out: a request matched to a dearer vehicle
    has one of its ``keep`` cheapest free (the others hold at most ``keep - 1``), and moving to it
    costs less.

    Parameters
    ----------
    f : Fleet
    rq : RequestState
    roads : Roads
        The oracle and the nodes' coordinates (:class:`starsplus.dispatch.candidates.Roads`).
    index : FleetIndex
        The vehicles by grid cell, made at ``batch.t_grid``: the movers' grid, and the parked
        vehicles' (read only with ``keep > 0``).
    points : Points
        The meeting points (:class:`starsplus.dispatch.meeting.Points`).
    batch : Batch
        The requests, their decision time, the grid's time and ``keep``.
    params : float64 array
        The scenario's scalars (``P_*``), the cost weights as the matching wants them.
    stats : int64 array
        The dispatch counters (``ST_*``), added to.
    cand : int array (V,)
        Scratch space for the candidates.
    options : Options
        Pruning on or off, the meeting-point search.
    found : Found
        Receives per pair ``ids[k] = (request, vehicle, i, j, m_p, m_d)`` and ``costs[k] = (cost,
        walk_p, walk_d)``.

    Returns
    -------
    int
        The number of pairs; requests without any are marked rejected.
    """
    reqs, t_dec, t_grid, keep = batch
    prune, exhaustive = options
    out_i, out_f = found
    c1, c2, max_extra = params[P_C1], params[P_C2], params[P_MAX_EXTRA]
    vmax, walk, t_total = params[P_VMAX], params[P_WALK], params[P_MAX_TOTAL]
    stops = stops_of(f)
    cap, t_loc, n_stops, s_kind = stops.cap, stops.t_loc, stops.n_stops, stops.s_kind
    scratch, pairs, args = search_buffers(stops.s_node.shape[1], points.indptr, exhaustive, params[P_WALK_SPEED],
                                          max_extra, c1, c2, params[P_INSERTION])
    bufs = Buffers(scratch, pairs)
    riders = Riders(rq.board_time, rq.direct)
    reach = Reach(prune, t_grid, vmax, walk)
    time_to, node_x, node_y = roads.time_to, roads.node_x, roads.node_y
    mp_indptr = points.indptr
    movers = index.movers
    visit = keep > 0 and prune  # the parked vehicles apart, best first
    top_key, top_item = np.empty(keep + 1), np.empty(keep + 1, np.int32)
    max_cap = cap.max()
    k = 0
    for r in reqs:
        stats[ST_REQUESTS] += 1
        p = rq.pas[r]
        if p > max_cap:
            reject(rq, I64(r), I64(R_CAPACITY))
            continue
        o, d = rq.origin[r], rq.dest[r]
        lp = rq.latest_pickup[r]
        args[A_T_NOW] = t_dec
        args[A_LATEST_P] = lp
        args[A_DROPOFF_BASE] = rq.time[r] + t_total
        cnt = vehicles_in_reach(f, rq, roads, movers, points, reach, o, t_dec, lp, cand, stats)
        walking = mp_indptr[o + 1] - mp_indptr[o] > 1 or mp_indptr[d + 1] - mp_indptr[d] > 1
        probe = Probe(o, t_dec, lp, 0.0, 0.0, 0.0, False, 0.0, 0.0)  # read only with visit
        pb = ParkedBound(c1, 0.0, vmax, d, 0.0, walking)
        if visit:
            probe = probe_of(node_x, node_y, time_to, points, o, t_dec, lp, t_grid, vmax, walk, prune)
            open_visit(index, probe)
            pb = parked_bound(node_x, node_y, time_to, points, probe, d, c1, vmax, walking)
        k0, n_top, beat = k, 0, np.inf
        c = 0
        while True:  # the movers in range, then (visit) the parked vehicles while one can cost beat or less
            if c < cnt:
                v = cand[c]
                c += 1
            elif visit:
                v = next_parked(f, roads, points, probe, index, pb, beat, stats)
                if v < 0:
                    break
            else:
                break
            stats[ST_EVALUATED] += 1
            idle = n_stops[v] == 0 or s_kind[v, 0] == K_ROAM
            args[A_T_START_LB] = max(t_loc[v], t_dec) if idle else t_loc[v]
            cost, i, j, m_p, m_d, wp, wd = meeting_insertion(stops, riders, time_to, v, o, d, p, points, args, bufs,
                                                             exhaustive)
            if cost < np.inf:
                out_i[k, 0], out_i[k, 1], out_i[k, 2], out_i[k, 3], out_i[k, 4], out_i[k, 5] = r, v, i, j, m_p, m_d
                out_f[k, 0], out_f[k, 1], out_f[k, 2] = cost, wp, wd
                k += 1
                if keep > 0:
                    n_top, beat = _cheapest(top_key, top_item, n_top, keep, cost)
        if visit:
            cnt += index.visit[3]
        if beat < np.inf:  # keep > 0: the pairs up to the keep-th cheapest
            m = k0
            for q in range(k0, k):
                if out_f[q, 0] <= beat:
                    out_i[m, :] = out_i[q, :]
                    out_f[m, :] = out_f[q, :]
                    m += 1
            k = m
        if cnt == 0:
            reject(rq, I64(r), I64(R_NO_RANGE))
            stats[ST_NO_RANGE] += 1
        elif k == k0:
            reject(rq, I64(r), I64(R_INFEASIBLE))
            stats[ST_INFEASIBLE] += 1
    return k


@njit(cache=True)
def apply_matches(f, rq, time_to, out_i, out_f, chosen, t_dec, params, stats):
    """Insert the chosen pairs (at most one per vehicle).

    Parameters
    ----------
    f : Fleet
        The fleet; each chosen vehicle gets its request's pickup and dropoff
        (:func:`~starsplus.dispatch.greedy.apply_insertion`).
    rq : RequestState
        Each chosen request gets its points, walks (m), ``ready``, ``direct`` and
        ``latest_dropoff`` (s), and is assigned.
    time_to : oracle
        The travel times (:func:`starsplus.oracle.query.tt`): the rider's direct time
        between the chosen points.
    out_i : int64 array (rows, 6)
        The pairs of :func:`batch_pairs` (``Found.ids``): per row request, vehicle,
        ``i``, ``j``, ``m_p``, ``m_d``.
    out_f : float64 array (rows, 3)
        ``Found.costs``: per row cost, ``walk_p`` (m), ``walk_d`` (m).
    chosen : int64 array
        The rows to insert (:func:`match`): at most one per request and per vehicle.
    t_dec : float, s
        Decision time: the riders start walking, the vehicles turn.
    params : float64 array
        The scenario's scalars (``P_*``): ``P_WALK_SPEED`` (m/s) and ``P_MAX_TOTAL``
        (s, T_total) are read.
    stats : int64 array
        The dispatch counters (``ST_*``); ``ST_SERVED`` is added to.
    """
    walk_speed, t_total = params[P_WALK_SPEED], params[P_MAX_TOTAL]
    for k in chosen:
        r, v, i, j, m_p, m_d = out_i[k, 0], out_i[k, 1], out_i[k, 2], out_i[k, 3], out_i[k, 4], out_i[k, 5]
        rq.pickup_node[r] = m_p
        rq.dropoff_node[r] = m_d
        rq.walk_pickup_m[r] = out_f[k, 1]
        rq.walk_dropoff_m[r] = out_f[k, 2]
        rq.ready[r] = t_dec + out_f[k, 1] / walk_speed
        rq.direct[r] = tt(time_to, m_p, m_d)
        rq.latest_dropoff[r] = rq.time[r] + t_total + rq.direct[r]
        apply_insertion(f, rq, I64(v), I64(i), I64(j), I64(r), t_dec)
        stats[ST_SERVED] += 1


@njit(cache=True)
def augmenting_matching(ptr, col, n_cols):
    """A maximum matching by augmenting paths (Kuhn's algorithm), rows in order, each row's columns
    tried in their order (``col[ptr[r]:ptr[r + 1]]``): a row takes its first free column; when none
    is free, a column whose row can move on to another of its own (depth first, each row again
    taking its first free column when it has one). Returns, per row, the position in ``col`` of its
    matched column, -1 for none."""
    n_rows = ptr.shape[0] - 1
    row_of = np.full(n_cols, -1, np.int64)  # the row matched to each column
    pos_of = np.full(n_rows, -1, np.int64)  # the position in col of each row's column
    seen = np.zeros(n_cols, np.int64)  # the search (row + 1) that last visited a column
    stack_row = np.empty(n_rows + 1, np.int64)
    stack_pos = np.empty(n_rows + 1, np.int64)
    for r0 in range(n_rows):
        depth = 0
        stack_row[0] = r0
        stack_pos[0] = ptr[r0]
        fresh = True  # the row on top has not been scanned for a free column yet
        while depth >= 0:
            r = stack_row[depth]
            if fresh:
                fresh = False
                free = -1
                for k in range(ptr[r], ptr[r + 1]):
                    if row_of[col[k]] < 0:
                        free = k
                        break
                if free >= 0:  # flip the path: each row takes the column it came by, the top one `free`
                    stack_pos[depth] = free + 1
                    for dd in range(depth, -1, -1):
                        kk = stack_pos[dd] - 1
                        row_of[col[kk]] = stack_row[dd]
                        pos_of[stack_row[dd]] = kk
                    break
            k = stack_pos[depth]
            if k == ptr[r + 1]:
                depth -= 1  # no column of this row leads to a free one: back up
                continue
            stack_pos[depth] = k + 1
            c = col[k]
            if seen[c] == r0 + 1:
                continue
            seen[c] = r0 + 1
            depth += 1  # c is taken (the scan found no free column): can its row move on?
            stack_row[depth] = row_of[c]
            stack_pos[depth] = ptr[row_of[c]]
            fresh = True
    return pos_of


#: the ways :func:`match` picks among maximum matchings (``dispatch.matching``, USTaRS+)
MATCHINGS = ("hopcroft-karp", "nearest-first", "min-cost")


def match(req: np.ndarray, veh: np.ndarray, cost: np.ndarray, weighted: bool,
          matching: str = "hopcroft-karp") -> np.ndarray:
    """Indices of the pairs chosen one-to-one (requests x vehicles), deterministic.

    ``weighted``: the maximum matchings of least total ``cost`` (WSTaRS+). Else a maximum matching
    chosen by ``matching`` (:data:`MATCHINGS`, USTaRS+): Hopcroft-Karp's (blind to cost), the
    augmenting paths over each request's candidates in order of ``cost``, or the least total cost.
    """
    if req.size == 0:
        return np.zeros(0, dtype=np.int64)
    ur, r_idx = np.unique(req, return_inverse=True)
    uv, v_idx = np.unique(veh, return_inverse=True)
    if weighted or matching == "min-cost":
        pair_of = np.full((ur.size, uv.size), -1, dtype=np.int64)
        pair_of[r_idx, v_idx] = np.arange(req.size)
        big = float(cost.max()) * 2 + 1e6  # above any feasible total: more matches always win
        mat = np.full((ur.size, uv.size), big)
        mat[r_idx, v_idx] = cost
        # here: scipy.optimize adds 0.2 s to every run's start
        from scipy.optimize import linear_sum_assignment

        rows, cols = linear_sum_assignment(mat)
        picked = pair_of[rows, cols]
        return np.sort(picked[(picked >= 0) & (mat[rows, cols] < big)])
    if matching == "nearest-first":
        order = np.lexsort((v_idx, cost, r_idx))  # by request, then cheapest, then vehicle
        ptr = np.searchsorted(r_idx[order], np.arange(ur.size + 1)).astype(np.int64)
        pos = augmenting_matching(ptr, v_idx[order].astype(np.int64), uv.size)
        return np.sort(order[pos[pos >= 0]])
    pair_of = np.full((ur.size, uv.size), -1, dtype=np.int64)
    pair_of[r_idx, v_idx] = np.arange(req.size)
    graph = csr_matrix((np.ones(req.size), (r_idx, v_idx)), shape=(ur.size, uv.size))
    col_of_row = maximum_bipartite_matching(graph, perm_type="column")
    rows = np.flatnonzero(col_of_row >= 0)
    return np.sort(pair_of[rows, col_of_row[rows]])


def route_durations(f: Fleet, vehicles: np.ndarray, t_dec: float, time_to: object) -> np.ndarray:
    """Duration (s) of each of ``vehicles``' plans as they stand at the decision time ``t_dec`` (s), a
    vehicle once however often it is listed (:func:`starsplus.dispatch.ilp.reassign.plan_durations`:
    0 for an idle vehicle)."""
    veh = np.unique(vehicles).astype(np.int64)
    dur = np.empty(veh.size)
    plan_durations(fleet_stops(f), veh, t_dec, time_to, dur)
    return dur[np.searchsorted(veh, vehicles)]


class BatchDispatcher(DispatcherBase):
    """USTaRS+ (``weighted=False``) and WSTaRS+ (``weighted=True``)."""

    def __init__(self, cfg: ScenarioConfig, weighted: bool) -> None:
        self.prune = bool(cfg.dispatch.pruning)
        self.exhaustive = cfg.dispatch.meeting_points == "exhaustive"
        self.weighted = weighted
        self.matching = cfg.dispatch.matching
        self.vmt_cost = cfg.dispatch.batch_cost in ("vmt", "route")  # the added driving time, no hold
        self.route_cost = cfg.dispatch.batch_cost == "route"
        self.cheapest = cfg.dispatch.batch_candidates == "cheapest"
        self.dt = cfg.rebalance.interval_s
        self.carry_over = bool(cfg.dispatch.batch_carry_over)
        self.carried = np.zeros(0, dtype=np.int64)  # requests waiting for the next batch
        self.iterations: list[float] = []
        self.late = cfg.dispatch.batch_decision == "next-interval"
        self.from_decision = cfg.dispatch.batch_limits_from == "decision"
        self.t_from = np.zeros(0)  # "decision": the time each request's limits count from (s)
        if self.from_decision:
            self.limits_from = {"interval_s": float(self.dt), "compute_delay_s": float(cfg.constraints.compute_delay_s),
                                "intervals": 2.0 if self.late else 1.0}
        self.held = np.zeros(0, dtype=np.int64)  # late: the last interval's requests, decided in the next one
        self.decided: tuple[int, int] | None = (0, 0) if self.late else None
        self._held_range = (0, 0)
        self._t_next = 0.0  # late: the start of the interval after the last one dispatched

    def warmup(self, sim: SimState) -> Callable[[], object] | None:
        """The assignment's kernel, compiled by signature in a second process on a first run."""
        return None if is_cached(apply_insertion) else (lambda: compile_apply_insertion(sim))

    def dispatch_window(self, sim: SimState, lo: int, hi: int, t_grid: float) -> None:
        """One batch: this interval's requests ``lo .. hi-1`` (``next-interval``: the last interval's) and
        those carried over, decided together at the end of the interval (``t_grid + interval_s``,
        seconds) by a one-to-one request-vehicle matching (most matches; ``weighted``: then least
        cost). Unmatched requests are rejected, or kept for the next batch when carry-over is on and
        they can still be picked up.
        """
        t0 = time.perf_counter()
        new = np.arange(lo, hi, dtype=np.int64)
        if self.late:  # this interval's requests wait for the next one; the last interval's are decided now
            new, self.held = self.held, new
            self.decided, self._held_range = self._held_range, (lo, hi)
            self._t_next = t_grid + self.dt
        reqs = np.concatenate([self.carried, new])
        n_v = sim.fleet.cap.shape[0]
        out_i = np.empty((reqs.size * n_v, 6), dtype=np.int64)
        out_f = np.empty((reqs.size * n_v, 3))
        params = sim.params.copy()
        if self.weighted and self.vmt_cost:
            params[P_C1], params[P_C2] = 1.0, 0.0  # added driving time only: the VMT the match adds
        t_dec = t_grid + self.dt  # the whole batch is decided at the end of its interval
        rq = self._limits(sim.rq, new, t_dec)
        mp = sim.meeting_points
        # "cheapest": the parked vehicles apart, visited best first; else every vehicle in the grid
        index = fleet_index(sim, self.prune and self.cheapest)
        keep = int(reqs.size) if self.cheapest else 0
        k = batch_pairs(sim.fleet, rq, Roads(sim.time_to, sim.next_hop_to, sim.node_x, sim.node_y), index,
                        Points(mp.indptr, mp.nodes, mp.dist_m), Batch(reqs, t_dec, t_grid, keep), params, sim.stats,
                        sim.cand, Options(self.prune, self.exhaustive), Found(out_i, out_f))
        cost = out_f[:k, 0]
        if self.weighted and self.route_cost:  # each pair's vehicle's whole route, not only what it adds
            cost = cost + route_durations(sim.fleet, out_i[:k, 1], t_dec, sim.time_to)
        chosen = match(out_i[:k, 0], out_i[:k, 1], cost, self.weighted, self.matching)
        apply_matches(sim.fleet, rq, sim.time_to, out_i, out_f, chosen, t_dec, sim.params, sim.stats)
        unmatched = np.setdiff1d(np.unique(out_i[:k, 0]), out_i[chosen, 0])
        sim.rq.status[unmatched] = RequestStatus.REJECTED
        sim.rq.reason[unmatched] = R_NOT_MATCHED
        if self.carry_over:
            self._carry(sim.rq, reqs, t_dec + self.dt)
        self.iterations.append(time.perf_counter() - t0)

    def _limits(self, rq: RequestState, new: np.ndarray, t_dec: float) -> RequestState:
        """The requests as the kernels see them: with ``decision``, a new request's limits move to this
        batch's decision time ``t_dec`` (s), its pickup limit in ``rq`` itself (the carry-over reads it), its
        total-delay limit in the ``time`` the kernels count it from (``rq.time`` stays the request time)."""
        if not self.from_decision:
            return rq
        if self.t_from.size != rq.time.size:
            self.t_from = rq.time.copy()
        rq.latest_pickup[new] += t_dec - self.t_from[new]
        self.t_from[new] = t_dec
        return rq._replace(time=self.t_from)

    def _carry(self, rq: RequestState, reqs: np.ndarray, t_next: float) -> None:
        """Keep this batch's rejected requests that can still be picked up after ``t_next``."""
        left = reqs[rq.status[reqs] == RequestStatus.REJECTED]
        keep = left[rq.latest_pickup[left] > t_next]
        rq.status[keep] = RequestStatus.PENDING  # their reason stays: it is the one reported if they never find a vehicle
        self.carried = keep

    def close(self, sim: SimState) -> None:
        """End of the day: the last interval's requests held for a late decision are decided (with the
        fleet as the loop left it); requests still carried are rejected with the reason of their last try."""
        if self.late and self.held.size:
            hi = int(self.held[-1]) + 1
            self.dispatch_window(sim, hi, hi, self._t_next)
        sim.rq.status[self.carried] = RequestStatus.REJECTED
        self.carried = self.carried[:0]
