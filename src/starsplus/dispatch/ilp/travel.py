"""``travel(v, T)``: the best route for a vehicle serving its riders and the requests of trip ``T``.

The paper's routing function of the ILP baseline (after Alonso-Mora et al. 2017), with its
meeting-point extension. A route is an order of the stops (the vehicle's remaining pickups and
dropoffs, and a pickup and a dropoff per request of ``T``) that respects precedence (a pickup
before its dropoff) and capacity; each stop of a new request may be moved to any meeting point of
its set (RP: the sets are ``{o}`` and ``{d}``); existing stops keep their node, which their riders
were told, and so does a request of ``T`` re-assigned from an earlier batch (``Requests.fixed_ready``).
Along the route the vehicle leaves a stop at ``max(arrival, ready)`` (it holds for a walker:
Transition-hold). Constraints: each boarding by its latest boarding time, each arrival
at a dropoff by its deadline; for a new request that deadline is ``time + T_total + tt(m_p, m_d)``
with ``m_p`` the pickup point chosen on the route. Cost: the route's duration (driving plus
holds, i.e. ``c1 = c2 = 1``), from the time the vehicle can leave its node; with
``ilp.cost = "delay"`` (not the paper's) the route found is the same, and it costs its riders' delay
(:func:`route_delay`).

The route search itself, and the riders' delay along a route, are in
:mod:`starsplus.dispatch.ilp.search`; this module builds its stop table from a vehicle's plan and a
trip, and writes a route found back as a stop list.
"""

from __future__ import annotations

import numpy as np

from starsplus._compile.cache import njit, njit_borrowing
from starsplus.dispatch.ilp.bundles import T_DROPOFF, T_PICKUP, Route, RouteStart, StopTable, Workspace
from starsplus.dispatch.ilp.search import route_delay, route_search
from starsplus.dispatch.plans import stops_of
from starsplus.model.fleet import K_DROPOFF, K_PICKUP, K_ROAM, depart, pop_stop
from starsplus.model.layouts import ASSIGNED, I64
from starsplus.oracle.query import tt

INF = np.inf


@njit_borrowing(cache=True)
def build_stops(plans, v, trip, k, requests, points, time_to, rules, insertion, table):
    """Fill the stop table of vehicle ``v`` of ``plans`` (:class:`~starsplus.dispatch.plans.Stops`) plus
    trip ``trip[:k]`` (request indices of ``requests``, a :class:`Requests`).

    The table's ``point_*`` arrays receive the candidate points. ``requests.fixed_ready[r]`` (s) is
    NaN for a request whose points are chosen here from its meeting-point sets (``points``, ready
    at ``rules.t_dec`` plus the walk); otherwise its points are fixed, ``requests.origin[r]`` and
    ``requests.dest[r]`` (a request re-assigned after its rider was told where to go: the caller
    passes the told points there), and its rider is ready at ``fixed_ready[r]`` (``point_walk`` 0:
    the walk is known). ``insertion`` as :attr:`TripSearch.insertion`.

    Returns ``(m, start, plan_s, keep_order)``: the stops in the table, the :class:`RouteStart`, the
    duration of the vehicle's current plan (the baseline of the trip's added cost) and whether the
    vehicle's stops keep their order; ``m = -1`` when the vehicle's list holds stops the ILP does
    not reorder (shifts) or the table would not fit.

    Parameters
    ----------
    plans : Stops
        The vehicles' stop lists (:class:`starsplus.dispatch.plans.Stops`: ``cap``,
        ``loc``, ``t_loc`` in s, ``n_stops``, ``onboard``, ``arrived``, the ``s_*``
        arrays ``(V, S)``, ``s_earliest`` and ``s_latest`` in s); a rebalancing trip
        is left out.
    v : int
        The vehicle (row of ``plans``).
    trip : int64 array
        The trip's requests (request indices), ``trip[:k]``.
    k : int
        How many requests the trip has.
    requests : Requests
        ``origin``, ``dest``, ``pas``, ``latest_pickup`` (s), ``time`` (s),
        ``fixed_ready`` (s, NaN: the points are free).
    points : Points
        The meeting-point sets (:class:`starsplus.dispatch.meeting.Points`: ``indptr``,
        ``nodes``, ``dist`` in m), read for the requests whose points are free.
    time_to : TravelTimes
        The oracle (:func:`starsplus.oracle.query.tt`): the current plan's legs.
    rules : TravelRules
        ``t_dec`` (s: the vehicle leaves no earlier when idle; walks start then),
        ``t_total`` (s) and ``walk_speed`` (m/s) are read.
    insertion : int
        0 exhaustive, 1 insertion (the vehicle's stops keep their order), >= 2
        insertion above that many stops.
    table : StopTable
        Receives the stops (``(M,)``, ``latest`` and ``base`` in s) and their candidate
        points (``point_node``, ``point_ready`` in s, ``point_walk`` in m).

    Returns
    -------
    (m, start, plan_s, keep_order) : (int, RouteStart, float, bool)
        The stops written to ``table`` (``-1``: none, the route cannot be searched),
        where and when the route starts (``t0`` in s), the duration of the current
        plan (s) and whether the vehicle's stops keep their order.
    """
    (cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node, s_kind, s_req, s_pass, s_earliest,
     s_latest) = plans
    rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed = requests
    mp_indptr, mp_nodes, mp_dist = points
    t_dec, t_total, walk_speed = rules.t_dec, rules.t_total, rules.walk_speed
    st_kind, st_pass, st_pre, st_seq, st_lo, st_hi, st_slot, st_latest, st_base, c_node, c_ready, c_walk = table
    cap = cap_all[v]
    start = loc_all[v]
    load0 = onboard_all[v]
    n = n_stops[v]
    if n > 0 and s_kind[v, 0] == K_ROAM:  # a rebalancing trip is dropped for a request
        n = 0
    t0 = max(t_loc_all[v], t_dec) if n == 0 else t_loc_all[v]
    first_fixed = n > 0 and arrived_all[v] == 1
    # the route must fit the vehicle's stop slots (dispatch.max_stops), not only the stop table
    if n + 2 * k > s_node.shape[1] or n + 2 * k > st_kind.shape[0]:
        return -1, RouteStart(t0, start, load0, cap, first_fixed), 0.0, False
    # insertion: 0 exhaustive, 1 insertion (existing order kept), >= 2 insertion above that many stops
    keep_order = insertion == 1 or (insertion >= 2 and n + 2 * k > insertion)
    nc = 0
    prev = start
    t = t0
    for q in range(n):
        kind = s_kind[v, q]
        if kind != K_PICKUP and kind != K_DROPOFF:  # only riders' stops are reordered
            return -1, RouteStart(t0, start, load0, cap, first_fixed), 0.0, False
        st_kind[q] = T_PICKUP if kind == K_PICKUP else T_DROPOFF
        st_pass[q] = s_pass[v, q]
        st_pre[q] = -1
        if kind == K_DROPOFF:
            for q2 in range(q):
                if s_req[v, q2] == s_req[v, q] and s_kind[v, q2] == K_PICKUP:
                    st_pre[q] = q2
        st_seq[q] = q - 1
        st_lo[q], st_hi[q], st_slot[q] = nc, nc + 1, -1
        st_latest[q] = s_latest[v, q]
        st_base[q] = 0.0
        c_node[nc], c_ready[nc], c_walk[nc] = s_node[v, q], s_earliest[v, q], 0.0
        nc += 1
        t = max(t + tt(time_to, prev, s_node[v, q]), s_earliest[v, q])
        prev = s_node[v, q]
    plan = t - t0
    m = n
    for j in range(k):
        r = trip[j]
        lp = rq_latest_p[r]
        # pickup: the points of M_origin the rider can reach before the latest boarding
        st_kind[m], st_pass[m], st_pre[m], st_seq[m], st_slot[m] = T_PICKUP, rq_pas[r], -1, -1, j
        st_lo[m] = nc
        o = rq_origin[r]
        fixed = not np.isnan(rq_fixed[r])
        if fixed:  # the point she was told, where she is (or will be) ready at rq_fixed[r]
            if rq_fixed[r] <= lp:
                c_node[nc], c_ready[nc], c_walk[nc] = o, rq_fixed[r], 0.0
                nc += 1
        else:
            for kp in range(mp_indptr[o], mp_indptr[o + 1]):
                ready = t_dec + mp_dist[kp] / walk_speed
                if ready > lp:
                    break  # sorted by distance
                c_node[nc], c_ready[nc], c_walk[nc] = mp_nodes[kp], ready, mp_dist[kp]
                nc += 1
        st_hi[m] = nc
        st_latest[m], st_base[m] = lp, 0.0
        m += 1
        st_kind[m], st_pass[m], st_pre[m], st_seq[m], st_slot[m] = T_DROPOFF, -rq_pas[r], m - 1, -1, j
        st_lo[m] = nc
        d = rq_dest[r]
        if fixed:
            c_node[nc], c_ready[nc], c_walk[nc] = d, -INF, 0.0
            nc += 1
        else:
            for kd in range(mp_indptr[d], mp_indptr[d + 1]):
                c_node[nc], c_ready[nc], c_walk[nc] = mp_nodes[kd], -INF, mp_dist[kd]
                nc += 1
        st_hi[m] = nc
        st_latest[m], st_base[m] = INF, rq_time[r] + t_total
        m += 1
    return m, RouteStart(t0, start, load0, cap, first_fixed), plan, keep_order


@njit(cache=True)
def trip_route(plans, v, trip, k, requests, points, time_to, rules, insertion, ws):
    """``travel(v, T)``: the best route's duration and its added duration over the current plan (s).

    Parameters
    ----------
    plans : Stops
        The vehicles' stop lists (:class:`starsplus.dispatch.plans.Stops`: ``cap``, ``loc``,
        ``t_loc`` in s, ``n_stops``, ``onboard``, ``arrived``, the ``s_*`` arrays ``(V, S)``). An
        empty hypothetical vehicle (the RR graph's) is a one-vehicle ``Stops`` with no stops.
    v : int
        The vehicle (row of ``plans``).
    trip : int array, k : int
        The trip's requests, ``trip[:k]``.
    requests : Requests
        ``origin``, ``dest``, ``pas``, ``latest_pickup`` (s), ``time`` (s), ``fixed_ready`` (s, NaN:
        the points are free; see :func:`build_stops`).
    points : Points
        The meeting-point sets (:class:`starsplus.dispatch.meeting.Points`: ``indptr``, ``nodes``,
        ``dist`` in m).
    time_to : TravelTimes
        The oracle.
    rules : TravelRules
        ``t_dec`` (s), ``t_total`` (s), ``walk_speed`` (m/s), ``budget`` (layer expansions).
    insertion : int
        0 exhaustive, 1 insertion (the vehicle's stops keep their order), >= 2 insertion above that
        many stops.
    ws : Workspace
        Scratch (:func:`workspace`); ``ws.route`` receives the route (stop order and points) for
        :func:`write_route` / :func:`apply_route`.

    Returns
    -------
    (cost_s, added_s, truncated) : (float, float, bool)
        The route's duration and its added duration over the current plan (with
        ``rules.delay_cost``: its riders' delay, :func:`route_delay`, and the delay it adds);
        ``inf`` when infeasible.
    """
    return _travel(plans, v, trip, k, requests, points, time_to, rules, insertion, ws, False)


@njit(cache=True)
def trip_feasible(plans, v, trip, k, requests, points, time_to, rules, insertion, ws):
    """Whether :func:`trip_route` (same parameters) finds a route: the same search, stopped at its first
    complete route (the RR graph needs feasibility only; exact, since the search up to there is the same).

    Parameters
    ----------
    plans : Stops
        The vehicles' stop lists (:class:`starsplus.dispatch.plans.Stops`, times in
        s); the RR graph's is a one-vehicle ``Stops``, empty, at a request's origin.
    v : int
        The vehicle (row of ``plans``).
    trip : int64 array
        The trip's requests (request indices), ``trip[:k]``.
    k : int
        How many requests the trip has.
    requests : Requests
        ``origin``, ``dest``, ``pas``, ``latest_pickup`` (s), ``time`` (s),
        ``fixed_ready`` (s, NaN: the points are free; see :func:`build_stops`).
    points : Points
        The meeting-point sets (:class:`starsplus.dispatch.meeting.Points`: ``indptr``,
        ``nodes``, ``dist`` in m).
    time_to : TravelTimes
        The oracle (:func:`starsplus.oracle.query.tt`).
    rules : TravelRules
        ``t_dec`` (s), ``t_total`` (s), ``walk_speed`` (m/s), ``budget`` (layer
        expansions).
    insertion : int
        0 exhaustive, 1 insertion (the vehicle's stops keep their order), >= 2
        insertion above that many stops.
    ws : Workspace
        Scratch (:func:`workspace`); ``ws.route`` receives the route when one is found.

    Returns
    -------
    bool
        Whether a feasible route was found within ``rules.budget`` expansions.
    """
    dur, _, _ = _travel(plans, v, trip, k, requests, points, time_to, rules, insertion, ws, True)
    return dur < INF


@njit(cache=True)
def _travel(plans, v, trip, k, requests, points, time_to, rules, insertion, ws, first_only):
    """:func:`trip_route`, or with ``first_only`` the first feasible route's (for :func:`trip_feasible`)."""
    table, route, alt = ws
    budget = rules.budget
    m, start, plan, keep_order = build_stops(plans, v, trip, k, requests, points, time_to, rules, insertion, table)
    if m < 0:
        return INF, INF, False
    n_old = m - 2 * k
    # the existing order first (the insertion heuristic): cheap, and its route bounds the full search
    dur, _, trunc = route_search(table, m, k, start, n_old >= 2, time_to, budget, INF, route, first_only)
    if n_old >= 2 and not keep_order and not (first_only and dur < INF):
        dur2, _, trunc = route_search(table, m, k, start, False, time_to, budget, start.t0 + dur, alt, first_only)
        if dur2 < dur:
            dur = dur2
            order, point = route
            alt_order, alt_point = alt
            for q in range(m):
                order[q] = alt_order[q]
                point[q] = alt_point[q]
    if rules.delay_cost and dur < INF and not first_only:
        d_route = route_delay(table, route, m, start, rules.t_total, time_to, False)
        return d_route, d_route - route_delay(table, route, n_old, start, rules.t_total, time_to, True), trunc
    return dur, dur - plan, trunc


@njit(cache=True)
def workspace(max_stops, max_trip, max_set):
    """Scratch for :func:`trip_route` (one per thread), a :class:`Workspace`: a stop table for ``max_stops``
    existing stops plus ``max_trip`` new requests with meeting-point sets of up to ``max_set`` points."""
    mm = max_stops + 2 * max_trip
    nc = max_stops + 2 * max_trip * max_set
    rows, rows_f = np.empty((7, mm), np.int64), np.empty((2, mm))
    table = StopTable(rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6], rows_f[0], rows_f[1],
                      np.empty(nc, np.int64), np.empty(nc), np.empty(nc))
    return Workspace(table, Route(np.empty(mm, np.int64), np.empty(mm, np.int64)),
                     Route(np.empty(mm, np.int64), np.empty(mm, np.int64)))


@njit(cache=True)
def write_route(ws, trip, n, k, src, v_src, dst, v_dst, rq_time, t_total, time_to):
    """Write the route left in ``ws`` (``n`` old stops of vehicle ``v_src`` of ``src``, plus ``trip[:k]``)
    as the stop list of vehicle ``v_dst`` of ``dst`` (both :class:`~starsplus.dispatch.plans.Stops`).

    ``src`` and ``dst`` may be the same row. A new dropoff is due by request time (``rq_time``, s)
    + ``t_total`` (s) + the direct time between the route's pickup and dropoff points. Returns the
    number of stops (the caller sets ``n_stops``).

    Parameters
    ----------
    ws : Workspace
        The route in ``ws.route`` (stop order and points, from :func:`trip_route`),
        read through the stop table ``ws.table`` (:func:`build_stops`).
    trip : int64 array
        The trip's requests (request indices), ``trip[:k]``.
    n : int
        The old stops in the route: the first ``n`` of vehicle ``v_src``'s list (0
        when a rebalancing trip was dropped).
    k : int
        How many requests the trip has.
    src : Stops
        Where the old stops are read (row ``v_src``).
    v_src : int
        The vehicle (row of ``src``) the route was searched for.
    dst : Stops
        Receives the stop list in row ``v_dst``: ``s_node``, ``s_kind``, ``s_req``,
        ``s_pass``, ``s_earliest`` and ``s_latest`` (s); ``n_stops`` is not set.
    v_dst : int
        The row of ``dst`` written.
    rq_time : float64 array (R,)
        Request times (s), by request index.
    t_total : float, s
        T_total.
    time_to : TravelTimes
        The oracle (:func:`starsplus.oracle.query.tt`): the direct time between a new
        request's pickup and dropoff points.

    Returns
    -------
    int
        The stops written, ``n + 2 * k``.
    """
    table, route, _ = ws
    st_kind, st_pass, _, _, _, _, st_slot, st_latest, _, c_node, c_ready, _ = table
    order, point = route
    src_node, src_kind, src_req, src_pass, src_e, src_l = (src.s_node, src.s_kind, src.s_req, src.s_pass,
                                                           src.s_earliest, src.s_latest)
    dst_node, dst_kind, dst_req, dst_pass, dst_e, dst_l = (dst.s_node, dst.s_kind, dst.s_req, dst.s_pass,
                                                           dst.s_earliest, dst.s_latest)
    m = n + 2 * k
    old_node, old_kind = src_node[v_src, :n].copy(), src_kind[v_src, :n].copy()
    old_req, old_pass = src_req[v_src, :n].copy(), src_pass[v_src, :n].copy()
    old_e, old_l = src_e[v_src, :n].copy(), src_l[v_src, :n].copy()
    pick_node = np.empty(max(k, 1), np.int64)
    for q in range(m):
        s = order[q]
        if st_kind[s] == T_PICKUP and st_slot[s] >= 0:
            pick_node[st_slot[s]] = c_node[point[q]]
    for q in range(m):
        s = order[q]
        c = point[q]
        if s < n:
            dst_node[v_dst, q], dst_kind[v_dst, q], dst_req[v_dst, q] = old_node[s], old_kind[s], old_req[s]
            dst_pass[v_dst, q], dst_e[v_dst, q], dst_l[v_dst, q] = old_pass[s], old_e[s], old_l[s]
            continue
        j = st_slot[s]
        r = trip[j]
        dst_node[v_dst, q], dst_req[v_dst, q], dst_pass[v_dst, q] = c_node[c], r, st_pass[s]
        if st_kind[s] == T_PICKUP:
            dst_kind[v_dst, q], dst_e[v_dst, q], dst_l[v_dst, q] = K_PICKUP, c_ready[c], st_latest[s]
        else:
            dst_kind[v_dst, q], dst_e[v_dst, q] = K_DROPOFF, -INF
            dst_l[v_dst, q] = rq_time[r] + t_total + tt(time_to, pick_node[j], c_node[c])
    return m


@njit(cache=True)
def apply_route(f, rq, v, trip, k, rules, ws, time_to):
    """Make the route left in ``ws`` by :func:`trip_route` vehicle ``v``'s stop list (of the
    :class:`~starsplus.model.fleet.Fleet` ``f``), and assign ``trip[:k]`` (in the
    :class:`~starsplus.model.fleet.RequestState` ``rq``); ``rules.t_dec`` is when the vehicle turns.

    Parameters
    ----------
    f : Fleet
        The fleet; vehicle ``v``'s stop list and ``n_stops`` are set. A rebalancing
        trip is dropped and, when the first stop changes, the vehicle turns at ``loc``
        (:func:`~starsplus.model.fleet.depart`).
    rq : RequestState
        Each request of the trip gets its points (``pickup_node``, ``dropoff_node``),
        walks (``walk_pickup_m``, ``walk_dropoff_m``, m), ``ready``,
        ``latest_dropoff`` and ``direct`` (s), ``status`` (assigned) and ``vehicle``;
        ``time`` (s) is read.
    v : int
        The vehicle, as in the :func:`trip_route` call that left the route.
    trip : int64 array
        The trip's requests (request indices), ``trip[:k]``, as in that call.
    k : int
        How many requests the trip has.
    rules : TravelRules
        ``t_dec`` (s, when the vehicle turns) and ``t_total`` (s) are read.
    ws : Workspace
        The route :func:`trip_route` left (``ws.route``, through ``ws.table``).
    time_to : TravelTimes
        The oracle (:func:`starsplus.oracle.query.tt`): the new dropoffs' deadlines and
        the riders' direct times.
    """
    t_dec, t_total = rules.t_dec, rules.t_total
    c_node, c_walk = ws.table.point_node, ws.table.point_walk
    order, point = ws.route
    stops = stops_of(f)
    n = f.n_stops[v]
    if n > 0 and f.s_kind[v, 0] == K_ROAM:
        depart(f, I64(v), t_dec)  # the rebalancing trip is overridden where the vehicle is now
        pop_stop(f, I64(v))
        n = 0
    elif n == 0 or order[0] != 0:
        depart(f, I64(v), t_dec)  # a new first stop: the vehicle turns at loc
    m = write_route(ws, trip, n, k, stops, v, stops, v, rq.time, t_total, time_to)
    f.n_stops[v] = m
    for q in range(m):
        if order[q] < n:
            continue
        r = f.s_req[v, q]
        c = point[q]
        if f.s_kind[v, q] == K_PICKUP:
            rq.pickup_node[r] = c_node[c]
            rq.walk_pickup_m[r] = c_walk[c]
            rq.ready[r] = f.s_earliest[v, q]
            rq.status[r] = ASSIGNED
            rq.vehicle[r] = v
        else:
            rq.dropoff_node[r] = c_node[c]
            rq.walk_dropoff_m[r] = c_walk[c]
            rq.latest_dropoff[r] = f.s_latest[v, q]
            rq.direct[r] = tt(time_to, rq.pickup_node[r], c_node[c])  # the pickup came earlier in the route
