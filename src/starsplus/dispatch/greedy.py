"""STaRS+ greedy dispatcher: each request, in time order, goes to the vehicle with the cheapest insertion.

For request ``r`` issued at ``t`` the decision is taken at ``t + C_run`` (the paper's computation
delay, which therefore counts in the rider's wait). Candidates come from
:mod:`starsplus.dispatch.candidates`; each is evaluated with the insertion search
(:func:`starsplus.dispatch.insertion.insert_pairs`, through
:func:`starsplus.dispatch.meeting.meeting_insertion` when riders walk); ties go to the lowest
vehicle id, so runs are deterministic. A request nobody can serve is rejected at once, with the reason.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from starsplus._compile.ahead import is_cached
from starsplus._compile.cache import njit, njit_borrowing
from starsplus.config import ScenarioConfig
from starsplus.dispatch.candidates import (
    Reach,
    Roads,
    probe_of,
    vehicles_in_reach,
)
from starsplus.dispatch.insertion import BOUND_SLACK_S, insert_pairs
from starsplus.dispatch.plans import Buffers, Plan, Riders, Rules, Stops, fleet_stops, plan_of, stops_of
from starsplus.dispatch.meeting import (
    A_BEST,
    A_DROPOFF_BASE,
    A_LATEST_P,
    A_RIDE_LB,
    A_T_NOW,
    A_T_START_LB,
    Points,
    meeting_insertion,
    search_buffers,
)
from starsplus.dispatch.parked import (
    fleet_index,
    join,
    joined_in_reach,
    next_parked,
    open_visit,
    parked_bound,
)
from starsplus.dispatch.protocol import DispatcherBase, SimState
from starsplus.model.fleet import (
    K_DROPOFF,
    K_PICKUP,
    K_ROAM,
    depart,
    insert_stop,
    pop_stop,
)
from starsplus.model.layouts import (
    ASSIGNED,
    I64,
    P_C1,
    P_C2,
    P_CRUN,
    P_INSERTION,
    P_MAX_EXTRA,
    P_MAX_TOTAL,
    P_VMAX,
    P_WALK,
    P_WALK_SPEED,
    REJECTED,
    ST_COST_BOUND,
    ST_EVALUATED,
    ST_INFEASIBLE,
    ST_NO_RANGE,
    ST_REQUESTS,
    ST_SERVED,
)
from starsplus.oracle.query import tt
from starsplus.types import RejectReason

R_NO_RANGE = int(RejectReason.NO_VEHICLE_IN_RANGE)
R_INFEASIBLE = int(RejectReason.NO_FEASIBLE_INSERTION)
R_CAPACITY = int(RejectReason.EXCEEDS_CAPACITY)


class Window(NamedTuple):
    """The requests :func:`greedy_window` dispatches: ``lo .. hi - 1``, of the interval that starts at ``t_grid``."""

    lo: int
    hi: int
    t_grid: float  # s, when the interval starts (and its vehicle grid was built)


class Options(NamedTuple):
    """The dispatcher's switches, from the scenario's ``dispatch`` table."""

    prune: bool  # dispatch.pruning: the candidate search's grid and radius (else every vehicle)
    exhaustive: bool  # dispatch.meeting_points = "exhaustive" (else the paper's two stages)


@njit_borrowing(cache=True)
def apply_insertion(f, rq, v, i, j, r, t_now):
    """Insert request ``r``'s pickup at ``i`` and dropoff at ``j`` (original positions) into ``v``.

    Parameters
    ----------
    f : Fleet
        The fleet; vehicle ``v``'s stop list gets the two stops. A rebalancing trip is
        dropped and, as when ``i == 0``, the vehicle turns at ``loc``
        (:func:`~starsplus.model.fleet.depart`).
    rq : RequestState
        Request ``r``'s ``pas``, ``pickup_node``, ``dropoff_node``, ``ready``,
        ``latest_pickup`` and ``latest_dropoff`` (s) are read (the caller has set them
        for the chosen points); its ``status`` and ``vehicle`` are set.
    v : int
        The vehicle.
    i, j : int
        The pickup and dropoff positions, ``i <= j``, in the stop list without a
        rebalancing trip, as the insertion search returns them: P before original
        stop ``i``, D before original stop ``j``.
    r : int
        The request.
    t_now : float, s
        Decision time: an idle vehicle (or one on a rebalancing trip) leaves ``loc``
        no earlier.
    """
    if f.n_stops[v] > 0 and f.s_kind[v, 0] == K_ROAM:
        depart(f, I64(v), t_now)  # the rebalancing trip is overridden where the vehicle is now
        pop_stop(f, I64(v))
    elif i == 0:
        depart(f, I64(v), t_now)
    p = rq.pas[r]
    insert_stop(f, I64(v), I64(j), I64(rq.dropoff_node[r]), I64(K_DROPOFF), I64(r), I64(-p), -np.inf,
                rq.latest_dropoff[r])
    insert_stop(f, I64(v), I64(i), I64(rq.pickup_node[r]), I64(K_PICKUP), I64(r), I64(p), rq.ready[r],
                rq.latest_pickup[r])
    rq.status[r] = ASSIGNED
    rq.vehicle[r] = v


@njit(cache=True, inline="always")  # inlined into greedy_window, which runs without reference counting: free
def _pair_insertion(stops, riders, rules, time_to, v, t_now, bufs, lp, p, o, d):
    """The cheapest insertion of the one pair ``bufs.pairs[0]`` = (o, d) into ``v`` (no walking), as
    :func:`starsplus.dispatch.meeting.meeting_insertion` returns it. Inlined: a call would pass its
    bundles' arrays field by field (some 150 words) for every candidate."""
    plan = plan_of(stops, v, time_to, t_now, bufs.scratch)
    cost, i, j, _, _ = insert_pairs(stops, riders, rules, time_to, plan, bufs, I64(1), lp, p)
    return cost, i, j, o, d, 0.0, 0.0


def pair_insertion_types(f, rq, time_to, cand: np.ndarray) -> tuple:
    """The numba types of :func:`_pair_insertion`'s call of ``insert_pairs`` in :func:`greedy_window`,
    so that a second process can compile it ahead, by signature (:meth:`GreedyDispatcher.warmup`). Kept
    in step with the call by a test (the cache holds one ``insert_pairs`` after a first run)."""
    from numba import typeof, types

    m2 = np.empty((1, 1))  # the scratch space and the pairs: float64, 2-d, C order
    return (typeof(fleet_stops(f)), typeof(Riders(rq.board_time, rq.direct)), typeof(Rules(0.0, 0.0, 0.0, 0)),
            typeof(time_to), typeof(Plan(0, 0, 0.0, 0.0, 0.0)), typeof(Buffers(m2, m2)), types.int64,
            types.float64, typeof(rq.pas).dtype)


def compile_apply_insertion(sim: SimState) -> None:
    """Compile :func:`apply_insertion` for ``sim``'s arrays, by signature (nothing is run): a warmup job."""
    from numba import typeof, types

    if not is_cached(apply_insertion):
        i64 = types.int64
        apply_insertion.compile((typeof(sim.fleet), typeof(sim.rq), i64, i64, i64, i64, types.float64))


@njit_borrowing(cache=True)
def reject(rq, r, reason):
    """Mark request ``r`` rejected with ``reason`` (one of the ``R_*`` codes)."""
    rq.status[r] = REJECTED
    rq.reason[r] = reason


@njit_borrowing(cache=True)
def _order_by_bound(cand, cnt, order, bound, loc, n_stops, s_kind, time_to, o, d, points, c1):
    """The candidates of a request with meeting points in the order :func:`greedy_window` evaluates
    them, with a lower bound on each one's cost (``order``, ``bound``). Returns ``cnt`` and a lower
    bound on the ride of any (pickup point, dropoff point) pair, ``min_{m_p in M_o} tt(m_p, d) -
    max_{m_d in M_d} tt(m_d, d)`` (s, the triangle inequality), for :func:`meeting_insertion`'s bound.

    An idle vehicle (no stop, or only a rebalancing trip) drives ``loc -> m_p -> m_d`` and may hold
    at ``m_p``: its cost ``c1 (tt(loc, m_p) + tt(m_p, m_d)) + c2 hold`` is at least
    ``c1 (tt(loc, d) - max_{m in M_d} tt(m, d))`` by the triangle inequality (``tt(loc, d) <=
    tt(loc, m_d) + tt(m_d, d)``), whatever pair the search takes. A vehicle with stops has no bound
    this cheap (a pickup on its way costs nothing): ``-inf``. The idle vehicle of least bound comes
    first, then those with stops, then the other idle ones, each skipped when its bound is above the
    best cost found so far: exact, since the winner (least cost, then least id) is never skipped.
    """
    mp_indptr, mp_nodes = points.indptr, points.nodes
    reach = 0.0  # max over M_d of tt(m_d, d)
    for kd in range(mp_indptr[d], mp_indptr[d + 1]):
        x = tt(time_to, mp_nodes[kd], d)
        if x > reach:
            reach = x
    ride = np.inf  # min over M_o of tt(m_p, d)
    for kp in range(mp_indptr[o], mp_indptr[o + 1]):
        x = tt(time_to, mp_nodes[kp], d)
        if x < ride:
            ride = x
    m = 0
    for k in range(cnt):
        v = cand[k]
        if n_stops[v] == 0 or s_kind[v, 0] == K_ROAM:
            continue
        order[m] = v
        bound[m] = -np.inf
        m += 1
    first = m
    least = np.inf
    for k in range(cnt):
        v = cand[k]
        if n_stops[v] == 0 or s_kind[v, 0] == K_ROAM:
            lb = c1 * (tt(time_to, loc[v], d) - reach - BOUND_SLACK_S)
            order[m] = v
            bound[m] = lb
            if lb < least:
                least = lb
                # swap it to the front of the idle ones
                order[first], order[m] = order[m], order[first]
                bound[first], bound[m] = bound[m], bound[first]
            m += 1
    if first < m and first > 0:
        # the idle vehicle of least bound first of all: its cost, often low, then lets
        # meeting_insertion's own bound leave out vehicles with stops too
        order[0], order[first] = order[first], order[0]
        bound[0], bound[first] = bound[first], bound[0]
    return m, ride - reach


def _bound_order(cand, cnt, order, bound, loc, n_stops, s_kind, time_to, o, d, mp_indptr, mp_nodes, c1):
    """:func:`_order_by_bound` with the meeting points' arrays one by one, from Python
    (``tests/test_meeting_points.py`` calls it so): plain Python, not a kernel."""
    no_dist = np.zeros(0)  # not read; of the dist array's type, so that this compiles the dispatcher's kernel
    return _order_by_bound(cand, cnt, order, bound, loc, n_stops, s_kind, time_to, o, d,
                           Points(mp_indptr, mp_nodes, no_dist), c1)


class Ask(NamedTuple):
    """One request as :func:`_price` reads it."""

    o: int  # the origin node
    d: int  # the destination node
    p: int  # riders
    t_now: float  # s, the decision time
    lp: float  # s, latest boarding


class Context(NamedTuple):
    """What pricing a vehicle for a request reads besides the request (:func:`_price`)."""

    stops: Stops
    riders: Riders
    rules: Rules
    time_to: object  # the oracle's travel times
    points: Points
    bufs: Buffers
    args: np.ndarray  # float64 (N_ARGS,): the request's scalars for meeting_insertion


@njit(cache=True, inline="always")
def _price(ctx, walking, singleton, exhaustive, ask, v, start_lb, b):
    """Price vehicle ``v`` for the request ``ask`` and keep it in ``b`` when it beats ``b``'s.

    ``start_lb`` (s): when ``v`` can start towards the request at the earliest. ``b`` (float64, 8):
    the best so far: cost, vehicle (-1: none), i, j, m_p, m_d, walk_p (m), walk_d (m); a vehicle
    beats it with a lower cost, or the same cost and a lower id, so the winner does not depend on
    the order vehicles are priced in.
    """
    stops, riders, rules, time_to, points, bufs, args = ctx
    o, d, p, t_now, lp = ask
    args[A_T_START_LB] = start_lb
    args[A_BEST] = b[0]
    if walking is None:
        # RP (every meeting-point set is the node itself): numba prunes the other branches
        # at compile time, so an RP run never compiles meeting_insertion
        cost, i, j, m_p, m_d, wp, wd = _pair_insertion(stops, riders, rules, time_to, v, t_now, bufs, lp, p, o, d)
    elif singleton:
        # no walking at either end: the only pair is (o, d); skip the meeting-point loop
        cost, i, j, m_p, m_d, wp, wd = _pair_insertion(stops, riders, rules, time_to, v, t_now, bufs, lp, p, o, d)
    else:
        cost, i, j, m_p, m_d, wp, wd = meeting_insertion(stops, riders, time_to, v, o, d, p, points, args, bufs,
                                                         exhaustive)
    if cost < b[0] or (cost == b[0] and b[1] >= 0 and v < b[1]):
        b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7] = cost, v, i, j, m_p, m_d, wp, wd


@njit(cache=True, inline="always")
def _price_movers(ctx, walking, singleton, exhaustive, ask, cand, order, bound, cnt, b, stats):
    """Price the movers in range, ``cand[:cnt]`` (with meeting points: ``order[:cnt]``, each skipped
    when its ``bound`` is above the best so far), into ``b`` (:func:`_price`)."""
    t_loc, n_stops, s_kind = ctx.stops.t_loc, ctx.stops.n_stops, ctx.stops.s_kind
    t_now = ask.t_now
    for k in range(cnt):
        v = cand[k]
        if walking is not None and not singleton:
            v = order[k]
            if bound[k] > b[0]:
                stats[ST_COST_BOUND] += 1  # an idle vehicle that cannot beat the best so far
                continue
        stats[ST_EVALUATED] += 1
        idle = n_stops[v] == 0 or s_kind[v, 0] == K_ROAM
        _price(ctx, walking, singleton, exhaustive, ask, v, max(t_loc[v], t_now) if idle else t_loc[v], b)


class Work(NamedTuple):
    """:func:`greedy_window`'s scratch space, made once per window (:func:`greedy_work`)."""

    scratch: np.ndarray  # float64 (SCRATCH_ROWS, S + 1): the timetable's rows
    pairs: np.ndarray  # float64 (pairs, 7): the (pickup point, dropoff point) pairs of a vehicle
    args: np.ndarray  # float64 (N_ARGS,): the request's scalars for meeting_insertion
    order: np.ndarray  # int64 (V,): meeting points, the candidates in evaluation order
    bound: np.ndarray  # float64 (V,): and a lower bound on each one's cost
    top: np.ndarray  # float64 (8,): the best vehicle so far (_price)


def greedy_work(sim: SimState, exhaustive: bool) -> Work:
    """The scratch space of :func:`greedy_window` for a simulation (:func:`search_buffers` and the rest):
    made outside the kernel, which then allocates nothing and runs without reference counting."""
    p = sim.params
    scratch, pairs, args = search_buffers(sim.fleet.s_node.shape[1], sim.meeting_points.indptr, exhaustive,
                                          p[P_WALK_SPEED], p[P_MAX_EXTRA], p[P_C1], p[P_C2], np.int64(p[P_INSERTION]))
    v = sim.cand.shape[0]
    return Work(scratch, pairs, args, np.empty(v, np.int64), np.empty(v), np.empty(8))


@njit_borrowing(cache=True)
def greedy_window(f, rq, roads, index, points, walking, window, params, stats, cand, options, work):
    """Dispatch requests ``window.lo .. window.hi - 1`` one by one (the STaRS+ greedy strategy), with meeting points.

    Each request prices the movers in range (:func:`~starsplus.dispatch.candidates.vehicles_in_reach`
    on ``index.movers``, and the vehicles joined to them), then the parked vehicles nearest first,
    up to the first grid cell whose bound is above the best cost (:mod:`starsplus.dispatch.parked`).

    Parameters
    ----------
    f : Fleet
    rq : RequestState
    roads : Roads
        The oracle and the nodes' coordinates (:class:`starsplus.dispatch.candidates.Roads`).
    index : FleetIndex
        The movers and the parked vehicles by grid cell, made at ``window.t_grid``
        (:func:`starsplus.dispatch.parked.fleet_index`); updated as parked vehicles are assigned.
    points : Points
        The meeting-point sets (:class:`starsplus.dispatch.meeting.Points`).
    walking : None or bool
        None when no rider walks (RP: every meeting-point set is the node alone): numba then prunes
        the meeting-point branches at compile time, so an RP run never compiles
        :func:`~starsplus.dispatch.meeting.meeting_insertion`. True otherwise.
    window : Window
        The requests and the interval's start.
    params : float64 array
        The scenario's scalars (``P_*``, :mod:`starsplus.model.layouts`).
    stats : int64 array
        The dispatch counters (``ST_*``), added to.
    cand : int array (V,)
        Scratch space for the candidates.
    options : Options
        Pruning on or off, the meeting-point search.
    work : Work
        The scratch space (:func:`greedy_work`): the kernel allocates nothing, so it is compiled
        without reference counting, and neither the bundles nor their fields cost its loops an
        incref/decref pair.
    """
    lo, hi, t_grid = window
    prune, exhaustive = options
    time_to, node_x, node_y = roads.time_to, roads.node_x, roads.node_y
    mp_indptr = points.indptr
    crun, c1, c2, max_extra, vmax, walk = (params[P_CRUN], params[P_C1], params[P_C2], params[P_MAX_EXTRA],
                                           params[P_VMAX], params[P_WALK])
    walk_speed = params[P_WALK_SPEED]
    # the bundles, and the arrays read here, once: attribute access on a NamedTuple inside the loops
    # costs atomic refcounting (the kernels called in them take no references)
    stops = stops_of(f)
    loc, t_loc, n_stops, s_kind = stops.loc, stops.t_loc, stops.n_stops, stops.s_kind
    cap = stops.cap
    max_cap = 0
    for v in range(cap.shape[0]):  # a loop, not f.cap.max(): numba's max takes ~1 s to compile on a first run
        if cap[v] > max_cap:
            max_cap = cap[v]
    paper = np.int64(params[P_INSERTION])
    rules = Rules(max_extra, c1, c2, paper)
    reach = Reach(prune, t_grid, vmax, walk)
    riders = Riders(rq.board_time, rq.direct)
    scratch, pairs, args, order, bound, top = work
    bufs = Buffers(scratch, pairs)
    lat_p, pas = rq.latest_pickup, rq.pas
    t_total = params[P_MAX_TOTAL]
    ctx = Context(stops, riders, rules, time_to, points, bufs, args)
    for r in range(lo, hi):
        stats[ST_REQUESTS] += 1
        p = pas[r]
        if p > max_cap:
            reject(rq, I64(r), I64(R_CAPACITY))
            continue
        t_now = rq.time[r] + crun
        o = rq.origin[r]
        d = rq.dest[r]
        lp, base_d = lat_p[r], rq.time[r] + t_total
        probe = probe_of(node_x, node_y, time_to, points, o, t_now, lp, t_grid, vmax, walk, prune)
        cnt = vehicles_in_reach(f, rq, roads, index.movers, points, reach, o, t_now, lp, cand, stats)
        cnt = joined_in_reach(f, rq, roads, points, probe, index, cand, cnt, stats)
        b = top
        b[0], b[1] = np.inf, -1
        args[A_T_NOW] = t_now
        args[A_LATEST_P] = lp
        args[A_DROPOFF_BASE] = base_d
        singleton = mp_indptr[o + 1] - mp_indptr[o] == 1 and mp_indptr[d + 1] - mp_indptr[d] == 1
        ride_lb = 0.0  # s, a lower bound on the ride of any (pickup point, dropoff point) pair
        if singleton:
            ride = tt(time_to, o, d)
            pairs[0, 0], pairs[0, 1], pairs[0, 2], pairs[0, 3], pairs[0, 4] = o, d, t_now, base_d + ride, ride
            ride_lb = ride
        if walking is not None and not singleton:
            cnt, ride_lb = _order_by_bound(cand, cnt, order, bound, loc, n_stops, s_kind, time_to, o, d, points, c1)
            args[A_RIDE_LB] = ride_lb
        ask = Ask(o, d, p, t_now, lp)
        in_range = cnt
        # RP prices the movers first: their best cost then cuts the parked vehicles' visit short. With
        # meeting points the parked vehicle of least bound comes first: its cost, often the best, lets
        # meeting_insertion's own bound leave out most movers after one lookup each
        movers_done = walking is None
        if walking is None:
            _price_movers(ctx, walking, singleton, exhaustive, ask, cand, order, bound, cnt, b, stats)
        # best first: the parked vehicles by a bound on their cost (starsplus.dispatch.parked), until
        # none left can beat the best so far
        to_d = walking is not None and not singleton  # with meeting points: the drive to the dropoff point too
        open_visit(index, probe)
        pb = parked_bound(node_x, node_y, time_to, points, probe, d, c1, vmax, to_d)
        while True:
            v = next_parked(f, roads, points, probe, index, pb, b[0], stats)
            if v < 0:
                break
            stats[ST_EVALUATED] += 1
            _price(ctx, walking, singleton, exhaustive, ask, v, max(t_loc[v], t_now), b)
            if not movers_done and b[1] >= 0:
                _price_movers(ctx, walking, singleton, exhaustive, ask, cand, order, bound, cnt, b, stats)
                movers_done = True
        in_range += index.visit[3]
        if not movers_done:
            _price_movers(ctx, walking, singleton, exhaustive, ask, cand, order, bound, cnt, b, stats)
        bv = np.int64(b[1])
        bi, bj, bmp, bmd, bwp, bwd = np.int64(b[2]), np.int64(b[3]), np.int64(b[4]), np.int64(b[5]), b[6], b[7]
        if bv >= 0:
            rq.pickup_node[r] = bmp
            rq.dropoff_node[r] = bmd
            rq.walk_pickup_m[r] = bwp
            rq.walk_dropoff_m[r] = bwd
            rq.ready[r] = t_now + bwp / walk_speed
            rq.direct[r] = tt(time_to, bmp, bmd)  # the rider's own shortest ride
            rq.latest_dropoff[r] = base_d + rq.direct[r]
            apply_insertion(f, rq, I64(bv), I64(bi), I64(bj), I64(r), t_now)
            join(index, I64(bv))
            stats[ST_SERVED] += 1
        elif in_range == 0:
            reject(rq, I64(r), I64(R_NO_RANGE))
            stats[ST_NO_RANGE] += 1
        else:
            reject(rq, I64(r), I64(R_INFEASIBLE))
            stats[ST_INFEASIBLE] += 1


class GreedyDispatcher(DispatcherBase):
    """The paper's STaRS+ (one request at a time, cheapest insertion)."""

    name = "stars+"

    def __init__(self, cfg: ScenarioConfig) -> None:
        self.prune = bool(cfg.dispatch.pruning)
        self.exhaustive = cfg.dispatch.meeting_points == "exhaustive"

    def warmup(self, sim: SimState) -> Callable[[], object] | None:
        """The insertion kernel its first run reaches after about 7 s of compiling, and the
        assignment's, compiled by signature in a second process (:mod:`starsplus._compile.ahead`)."""
        if is_cached(insert_pairs) and is_cached(apply_insertion):
            return None
        types = pair_insertion_types(sim.fleet, sim.rq, sim.time_to, sim.cand)

        def job() -> None:  # in the order the parent reaches them
            if not is_cached(insert_pairs):
                insert_pairs.compile(types)
            compile_apply_insertion(sim)

        return job

    def dispatch_window(self, sim: SimState, lo: int, hi: int, t_grid: float) -> None:
        """Requests ``lo .. hi-1`` one at a time, in order, each given its cheapest feasible insertion
        (or rejected) at its request time; ``t_grid`` (seconds) starts the interval.
        """
        mp = sim.meeting_points
        # None: every node's set is the node alone (RP), so greedy_window is compiled without meeting points
        walking = None if mp.nodes.shape[0] == mp.indptr.shape[0] - 1 else True
        greedy_window(sim.fleet, sim.rq, Roads(sim.time_to, sim.next_hop_to, sim.node_x, sim.node_y),
                      fleet_index(sim, self.prune),
                      Points(mp.indptr, mp.nodes, mp.dist_m), walking, Window(lo, hi, t_grid), sim.params, sim.stats,
                      sim.cand, Options(self.prune, self.exhaustive), greedy_work(sim, self.exhaustive))


__all__ = ["K_PICKUP", "GreedyDispatcher", "apply_insertion", "greedy_window"]
