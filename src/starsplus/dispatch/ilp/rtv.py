"""The RV and RTV graphs of a batch (paper, 'RV Graph' and 'RTV Graph'; Alonso-Mora et al. 2017).

* **RV edges** (request-vehicle): ``travel(v, {r})`` is feasible; candidates come from the same
  grid / great-circle / oracle-bound search as the other dispatchers, and each request keeps its
  best ``n`` vehicles (paper: 30) by added route time, ties to the lower vehicle id.
* **RR edges** (request-request): a hypothetical empty vehicle starting at either origin at the
  decision time can serve both, decided only for two requests that share an RV vehicle (the only
  pairs the RTV search reads). Only feasibility counts here, so the route search stops at its
  first route (:func:`~starsplus.dispatch.ilp.travel.trip_feasible`), after a great-circle bound
  and the oracle's bound on reaching a pickup point in time (both exact).
* **RTV edges** (trip-vehicle); ``travel`` of a trip is the full search (:func:`trip_route`) or,
  with meeting points by default, insertion along the trip (each member in turn into the route of the
  members before it; a trip's route is kept, so its extensions cost one insertion each): per
  vehicle, trips of size 1 are its RV edges; a trip of size
  ``k`` is grown from one of size ``k - 1`` by a request with a higher index that is RR-linked to
  every member and whose every ``(k - 1)``-subset is already a feasible trip of that vehicle (the
  clique condition), and is kept when ``travel`` finds it feasible. The paper's per-vehicle time
  budget (3 s) is a budget of ``travel`` calls here, so that runs stay reproducible.

Every kernel runs in parallel over requests or vehicles (``prange``, both cores); each item
writes only its own output slots, so results do not depend on the thread schedule.

Trips are held as packed keys: up to four batch-local request indices of 16 bits, ascending,
the first in the highest bits, so that numeric order is lexicographic order.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from starsplus._compile.cache import njit
from starsplus.dispatch.ilp.bundles import TripRoutes
from starsplus.dispatch.ilp.travel import (
    trip_feasible,
    trip_route,
    workspace,
    write_route,
)
from starsplus.dispatch.plans import Stops
from starsplus.model.fleet import K_ROAM
from starsplus.oracle.query import tt

MAX_TRIP = 4  # requests per trip the packed keys hold

# _NO_UNPACKING: the parallel kernels (rv_costs, rr_edges, rtv_trips) take a bundle's fields one
# assignment each (``a = bundle.a``) where they start, never by unpacking it (``a, b = bundle``, or
# ``a, b = bundle.a, bundle.b`` of different types): in a ``parallel=True`` kernel numba (0.68) makes
# the arrays of such a tuple copies, so what the loop writes to them is lost (and the reads cost a
# copy). The kernels they call are compiled apart and unpack as usual. The oracle arrives apart
# (``time_to``), and ``roads`` holds no oracle there (:func:`starsplus.dispatch.ilp.dispatcher.flat_roads`):
# the cover cache is itself a NamedTuple, and a parallel loop takes no NamedTuple nested in another
# nor one a getattr made (numba's parfor lowering).


@njit(cache=True)
def pack(members, k):
    """Pack the first ``k`` (<= :data:`MAX_TRIP`) request indices of ``members`` into one int64 key,
    16 bits each, ``index + 1`` so that 0 means no member (inverse of :func:`unpack`).
    """
    key = np.int64(0)
    for i in range(k):
        key |= np.int64(members[i] + 1) << np.int64(16 * (MAX_TRIP - 1 - i))
    return key


@njit(cache=True)
def unpack(key, out):
    """Members of a packed trip into ``out``; returns the trip size."""
    k = 0
    for i in range(MAX_TRIP):
        m = (key >> np.int64(16 * (MAX_TRIP - 1 - i))) & np.int64(0xFFFF)
        if m == 0:
            break
        out[i] = m - 1
        k += 1
    return k


@njit(cache=True)
def _one_vehicle(max_stops):
    """An empty one-vehicle :class:`~starsplus.dispatch.plans.Stops` of ``max_stops`` slots: a route in
    the making, or the RR graph's hypothetical vehicle."""
    s = max_stops
    return Stops(np.zeros(1, np.int32), np.zeros(1, np.int32), np.zeros(1), np.zeros(1, np.int32),
                 np.zeros(1, np.int32), np.zeros(1, np.int8), np.zeros((1, s), np.int32), np.zeros((1, s), np.int8),
                 np.zeros((1, s), np.int32), np.zeros((1, s), np.int32), np.zeros((1, s)), np.zeros((1, s)))


@njit(cache=True)
def _trip_routes(slab, max_stops):
    """Empty :class:`TripRoutes` for one vehicle's slab: no trip's route made yet (``n_stops`` 0)."""
    s = max_stops
    return TripRoutes(np.zeros(slab, np.int64), np.empty((slab, s), np.int32), np.empty((slab, s), np.int8),
                      np.empty((slab, s), np.int32), np.empty((slab, s), np.int32), np.empty((slab, s)),
                      np.empty((slab, s)), np.empty(slab))


@njit(cache=True)
def _save(partial, routes, t):
    """Keep the route in the making (``partial``, a one-vehicle Stops) as trip ``t``'s."""
    n = partial.n_stops[0]
    routes.n_stops[t] = n
    routes.s_node[t, :n] = partial.s_node[0, :n]
    routes.s_kind[t, :n] = partial.s_kind[0, :n]
    routes.s_req[t, :n] = partial.s_req[0, :n]
    routes.s_pass[t, :n] = partial.s_pass[0, :n]
    routes.s_earliest[t, :n] = partial.s_earliest[0, :n]
    routes.s_latest[t, :n] = partial.s_latest[0, :n]


@njit(cache=True)
def _load(partial, routes, t):
    """Put trip ``t``'s route back in the route in the making."""
    n = routes.n_stops[t]
    partial.n_stops[0] = n
    partial.s_node[0, :n] = routes.s_node[t, :n]
    partial.s_kind[0, :n] = routes.s_kind[t, :n]
    partial.s_req[0, :n] = routes.s_req[t, :n]
    partial.s_pass[0, :n] = routes.s_pass[t, :n]
    partial.s_earliest[0, :n] = routes.s_earliest[t, :n]
    partial.s_latest[0, :n] = routes.s_latest[t, :n]


@njit(cache=True)
def _chain_root(plans, v, r, requests, points, time_to, rules, insertion, ws, partial, single):
    """First step of ``travel(v, T)`` by insertion along the trip: request ``r`` alone into vehicle
    ``v``'s list (the full search; ``single`` is the one-request trip's scratch). Returns
    ``(duration_s, plan_s)``; when feasible its route is left in ``partial`` (a one-vehicle
    Stops) for the next members."""
    single[0] = r
    dur, added, _ = trip_route(plans, v, single, 1, requests, points, time_to, rules, insertion, ws)
    if dur == np.inf:
        return dur, np.inf
    cap, loc, t_loc, n_stops, onboard, arrived, _, s_kind, _, _, _, _ = plans
    p_cap, p_loc, p_t_loc, p_n_stops, p_onboard, p_arrived, _, _, _, _, _, _ = partial
    n_old = n_stops[v]
    if n_old > 0 and s_kind[v, 0] == K_ROAM:
        n_old = 0
    p_cap[0], p_loc[0], p_onboard[0] = cap[v], loc[v], onboard[v]
    p_t_loc[0] = t_loc[v] if n_old > 0 else max(t_loc[v], rules.t_dec)
    p_arrived[0] = arrived[v] if n_old > 0 else 0
    p_n_stops[0] = write_route(ws, single, n_old, 1, plans, v, partial, 0, requests.time, rules.t_total, time_to)
    return dur, dur - added


@njit(cache=True)
def _chain_step(partial, r, requests, points, time_to, rules, ws, single, keep):
    """Next step: request ``r`` inserted into the route in ``partial``, the earlier stops kept in order.
    Returns the route's duration (s, ``inf`` if infeasible); with ``keep`` the new route replaces
    the one in ``partial``."""
    single[0] = r
    dur, _, _ = trip_route(partial, 0, single, 1, requests, points, time_to, rules, 1, ws)
    if keep and dur < np.inf:
        p_n_stops = partial.n_stops
        p_n_stops[0] = write_route(ws, single, p_n_stops[0], 1, partial, 0, partial, 0, requests.time,
                                   rules.t_total, time_to)
    return dur


@njit(parallel=True, cache=True)
def rv_costs(plans, reqs, candidates, requests, roads, time_to, points, rules, insertion, max_set, out_cost):
    """The RV graph's costs: the added route time of ``travel(v, {r})`` for every candidate pair.

    Parameters
    ----------
    plans : Stops
        The vehicles' stop lists (:class:`starsplus.dispatch.plans.Stops`: ``cap``, ``loc``,
        ``t_loc`` (s), ``n_stops``, ``onboard``, ``arrived``; ``s_node``, ``s_kind``, ``s_req``,
        ``s_pass``, ``s_earliest`` (s), ``s_latest`` (s), ``(V, S)``), with the re-assignable
        requests taken off.
    reqs : int64 array (n,)
        The batch's requests.
    candidates : Candidates
        Per batch request its candidate vehicles (``ptr`` (n + 1,), ``vehicle``).
    requests : Requests
        ``origin``, ``dest``, ``pas``, ``latest_pickup`` (s), ``time`` (s), ``fixed_ready`` (s, NaN:
        points free), per request.
    roads : Roads
        ``time_to`` (the oracle) is read.
    time_to : TravelTimes
        The oracle's travel times (the matrix or the cover cache), apart from ``roads``: a parallel
        loop takes no NamedTuple nested in another (``roads.time_to`` is not read).
    points : Points
        The meeting-point sets (``indptr``, ``nodes``, ``dist`` in m).
    rules : TravelRules
        ``t_dec`` (s), ``t_total`` (s), ``walk_speed`` (m/s), ``budget`` (layer expansions).
    insertion : int
        :attr:`TripSearch.insertion`.
    max_set : int
        The largest meeting-point set.
    out_cost : float64 array (E,)
        Receives per candidate pair the added time (s), ``inf``: infeasible.
    """
    cand_ptr = candidates.ptr  # one by one: see _NO_UNPACKING
    cand_veh = candidates.vehicle
    max_stops = plans.s_node.shape[1]
    for i in prange(reqs.shape[0]):
        ws = workspace(max_stops, 1, max_set)
        trip = np.empty(1, np.int64)
        trip[0] = reqs[i]
        for e in range(cand_ptr[i], cand_ptr[i + 1]):
            _, added, _ = trip_route(plans, cand_veh[e], trip, 1, requests, points, time_to, rules, insertion, ws)
            out_cost[e] = added


@njit(cache=True)
def shared_vehicle_pairs(rv, n):
    """``need[i, j]``: batch requests ``i`` and ``j`` are both RV requests of some vehicle.

    The RTV search reads the RR graph only for two RV requests of the vehicle it extends trips for,
    so the RR graph is decided for these pairs alone: the same trips, without the pairs no vehicle
    could take together (at 3.5x most of the pairs that pass the distance bounds are a few
    kilometres apart and share no vehicle).

    Parameters
    ----------
    rv : RvGraph
        Per vehicle its RV requests, CSR (``ptr``, batch-local ``req``; ``vehicles`` and ``cost``
        are not read).
    n : int
        Requests in the batch.

    Returns
    -------
    bool array (n, n)
    """
    rv_ptr, rv_req = rv.ptr, rv.req
    need = np.zeros((n, n), np.bool_)
    for iv in range(rv_ptr.shape[0] - 1):
        for e in range(rv_ptr[iv], rv_ptr[iv + 1]):
            for f in range(e + 1, rv_ptr[iv + 1]):
                need[rv_req[e], rv_req[f]] = True
                need[rv_req[f], rv_req[e]] = True
    return need


@njit(parallel=True, cache=True)
def rr_edges(reqs, requests, roads, time_to, points, rules, reach, cap_hyp, max_set, max_stops, need, rr_graph):
    """The RR graph: ``rr_graph[i, j]``, an empty vehicle at either origin can serve batch requests ``i`` and ``j``.

    Only the pairs with ``need[i, j]`` (:func:`shared_vehicle_pairs`) are decided; the others stay
    ``False``, which no trip reads. A great-circle bound is checked before the oracle's: no
    vehicle covers more than ``v_max`` metres of straight line per second, and every pickup point
    of a request lies within ``D_w`` of her origin (a fixed point is the origin itself), so a
    pair that fails it fails the oracle's check too (exact: the same edges, fewer lookups).

    Parameters
    ----------
    reqs : int64 array (n,)
        The batch's requests.
    requests : Requests
        ``origin``, ``dest``, ``pas``, ``latest_pickup`` (s), ``time`` (s), ``fixed_ready`` (s).
    roads : Roads
        ``time_to`` (the oracle), ``node_x``, ``node_y`` (m) are read.
    time_to : TravelTimes
        The oracle's travel times (the matrix or the cover cache), apart from ``roads``: a parallel
        loop takes no NamedTuple nested in another (``roads.time_to`` is not read).
    points : Points
        The meeting-point sets (``indptr``, ``nodes``, ``dist`` in m).
    rules : TravelRules
        ``t_dec`` (s, when the hypothetical vehicle is at the origin), ``t_total`` (s),
        ``walk_speed`` (m/s), ``budget``.
    reach : Reach
        ``vmax`` (m/s, the largest straight-line speed of any edge) and ``walk_m`` (D_w, m) are read.
    cap_hyp : int
        The hypothetical vehicle's seats (the fleet's largest).
    max_set, max_stops : int
        The largest meeting-point set; stop slots per vehicle (size the workspace).
    need : bool array (n, n)
        The pairs to decide.
    rr_graph : bool array (n, n)
        Receives the RR edges (symmetric).
    """
    rq_origin = requests.origin  # one by one: see _NO_UNPACKING
    rq_pas = requests.pas
    rq_latest_p = requests.latest_pickup
    rq_fixed = requests.fixed_ready
    mp_indptr = points.indptr
    mp_nodes = points.nodes
    node_x = roads.node_x
    node_y = roads.node_y
    t_dec = rules.t_dec
    vmax = reach.vmax
    walk_m = reach.walk_m
    n = reqs.shape[0]
    for i in prange(n):
        ws = workspace(max_stops, 2, max_set)
        hyp = _one_vehicle(ws.table.kind.shape[0])  # the empty vehicle, at an origin at t_dec
        hyp_loc = hyp.loc
        hyp.cap[0] = cap_hyp
        hyp.t_loc[0] = t_dec
        trip = np.empty(2, np.int64)
        for j in range(i + 1, n):
            a, b = reqs[i], reqs[j]
            if not need[i, j] or rq_pas[a] + rq_pas[b] > cap_hyp:
                continue
            ok = False
            for first in range(2):
                s, t = (a, b) if first == 0 else (b, a)
                # cheap bound: from s's origin, some pickup point of t must be reachable in time
                reach_t = False
                o = rq_origin[t]
                fixed = not np.isnan(rq_fixed[t])
                radius = (rq_latest_p[t] - t_dec) * vmax + (0.0 if fixed else walk_m)
                dx = node_x[rq_origin[s]] - node_x[o]
                dy = node_y[rq_origin[s]] - node_y[o]
                if radius < 0.0 or dx * dx + dy * dy > radius * radius:
                    continue  # too far even in a straight line at v_max
                if fixed:  # her point is fixed: rq_origin[t] itself
                    reach_t = t_dec + tt(time_to, rq_origin[s], o) <= rq_latest_p[t]
                else:
                    for kp in range(mp_indptr[o], mp_indptr[o + 1]):
                        if t_dec + tt(time_to, rq_origin[s], mp_nodes[kp]) <= rq_latest_p[t]:
                            reach_t = True
                            break
                if not reach_t:
                    continue
                trip[0], trip[1] = s, t
                hyp_loc[0] = rq_origin[s]
                if trip_feasible(hyp, 0, trip, 2, requests, points, time_to, rules, 0, ws):
                    ok = True
                    break
            rr_graph[i, j] = ok
            rr_graph[j, i] = ok


@njit(cache=True)
def _has(keys, lo, hi, key):
    """Binary search of ``key`` in the sorted ``keys[lo:hi]``."""
    end = hi
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo < end and keys[lo] == key


@njit(parallel=True, cache=True)
def rtv_trips(plans, rv, rr_graph, reqs, requests, roads, time_to, points, rules, search, out):
    """The RTV graph: the feasible trips of each vehicle, into per-vehicle slabs of ``out``.

    Parameters
    ----------
    plans : Stops
        The vehicles' stop lists (``cap``, ``loc``, ``t_loc`` (s), ``n_stops``, ``onboard``,
        ``arrived``, ``s_*`` ``(V, S)``), the re-assignable requests taken off.
    rv : RvGraph
        ``vehicles`` (Vb,), per vehicle its RV edges (CSR ``ptr``, batch-local ``req`` ascending,
        ``cost`` s).
    rr_graph : bool array (n, n)
        The RR graph (:func:`rr_edges`).
    reqs : int64 array (n,)
        The batch's requests.
    requests : Requests
        ``origin``, ``dest``, ``pas``, ``latest_pickup`` (s), ``time`` (s), ``fixed_ready`` (s).
    roads : Roads
        ``time_to`` (the oracle) is read.
    time_to : TravelTimes
        The oracle's travel times (the matrix or the cover cache), apart from ``roads``: a parallel
        loop takes no NamedTuple nested in another (``roads.time_to`` is not read).
    points : Points
        The meeting-point sets (``indptr``, ``nodes``, ``dist`` in m).
    rules : TravelRules
        ``t_dec`` (s), ``t_total`` (s), ``walk_speed`` (m/s), ``budget`` (layer expansions).
    search : TripSearch
        ``insertion``, ``max_set``, ``max_trip``, ``max_calls`` (travel() calls per vehicle),
        ``chain`` (insertion along the trip).
    out : RtvTrips
        Receives per vehicle of ``rv`` its trips (``key`` packed, ``cost`` s added) in a slab of
        ``key.shape[1]``, their number ``n`` and whether the search was ``truncated``.
    """
    vehicles = rv.vehicles  # one by one: see _NO_UNPACKING
    rv_ptr = rv.ptr
    rv_req = rv.req
    rv_cost = rv.cost
    cap = plans.cap
    rq_pas = requests.pas
    insertion = search.insertion
    max_set = search.max_set
    max_trip = search.max_trip
    max_calls = search.max_calls
    chain = search.chain
    out_key = out.key
    out_cost = out.cost
    out_n = out.n
    out_trunc = out.truncated
    slab = out_key.shape[1]
    max_stops = plans.s_node.shape[1]
    for iv in prange(vehicles.shape[0]):
        v = vehicles[iv]
        ws = workspace(max_stops, max_trip, max_set)
        partial = _one_vehicle(max_stops)
        routes = _trip_routes(slab if chain else 1, max_stops)
        routes_n = routes.n_stops
        routes_plan = routes.plan
        single = np.empty(1, np.int64)
        members = np.empty(MAX_TRIP, np.int64)
        sub = np.empty(MAX_TRIP, np.int64)
        trip = np.empty(MAX_TRIP, np.int64)
        n_t = 0
        for e in range(rv_ptr[iv], rv_ptr[iv + 1]):  # size 1: the RV edges
            if n_t < slab:
                single[0] = rv_req[e]  # the vehicle's scratch key, not a new array per edge
                out_key[iv, n_t] = pack(single, 1)
                out_cost[iv, n_t] = rv_cost[e]
                n_t += 1
        lo, hi = 0, n_t
        calls = 0
        stop = False
        for size in range(2, max_trip + 1):
            if stop or hi == lo:
                break
            for t in range(lo, hi):
                k = unpack(out_key[iv, t], members)
                load = 0
                for q in range(k):
                    load += rq_pas[reqs[members[q]]]
                for e in range(rv_ptr[iv], rv_ptr[iv + 1]):
                    r = rv_req[e]
                    if r <= members[k - 1] or load + rq_pas[reqs[r]] > cap[v]:
                        continue
                    clique = True
                    for q in range(k):
                        if not rr_graph[members[q], r]:
                            clique = False
                            break
                    if not clique:
                        continue
                    if k >= 2:  # every (size-1)-subset with r must be a trip of this vehicle
                        for drop in range(k):
                            w = 0
                            for q in range(k):
                                if q != drop:
                                    sub[w] = members[q]
                                    w += 1
                            sub[w] = r
                            if not _has(out_key[iv], lo, hi, pack(sub, k)):
                                clique = False
                                break
                        if not clique:
                            continue
                    if calls >= max_calls or n_t >= slab:
                        stop = True
                        break
                    calls += 1
                    for q in range(k):
                        trip[q] = reqs[members[q]]
                    trip[k] = reqs[r]
                    if chain:
                        # the trip's route is its parent's (this trip less r, kept when the parent was
                        # made; a single request's made here) with r inserted: one travel() per trip
                        if routes_n[t] == 0:
                            d1, plan = _chain_root(plans, v, trip[0], requests, points, time_to, rules, insertion,
                                                   ws, partial, single)
                            routes_n[t] = -1
                            if d1 < np.inf:
                                _save(partial, routes, t)
                                routes_plan[t] = plan
                        added = np.inf
                        if routes_n[t] > 0:
                            _load(partial, routes, t)
                            keep = k + 1 < max_trip
                            dur = _chain_step(partial, trip[k], requests, points, time_to, rules, ws, single, keep)
                            if dur < np.inf:
                                added = dur - routes_plan[t]
                                if keep:
                                    _save(partial, routes, n_t)
                                    routes_plan[n_t] = routes_plan[t]
                    else:
                        _, added, _ = trip_route(plans, v, trip, k + 1, requests, points, time_to, rules, insertion,
                                                 ws)
                    if added < np.inf:
                        members[k] = r
                        out_key[iv, n_t] = pack(members, k + 1)
                        out_cost[iv, n_t] = added
                        n_t += 1
                if stop:
                    break
            lo, hi = hi, n_t
        out_n[iv] = n_t
        out_trunc[iv] = stop
