"""``travel(v, T)``: the best route for a vehicle serving its riders and the requests of trip ``T``.

The paper's routing function of the ILP baseline (after Alonso-Mora et al. 2017), with its
meeting-point extension. A route is an order of the stops (the vehicle's remaining pickups and
dropoffs, and a pickup and a dropoff per request of ``T``) that respects precedence (a pickup
before its dropoff) and capacity; each stop of a new request may be moved to any meeting point of
its set (RP: the sets are ``{o}`` and ``{d}``); existing stops keep their node, which their riders
were told, and so does a request of ``T`` re-assigned from an earlier batch (``rq_fixed``).
Along the route the vehicle leaves a stop at ``max(arrival, ready)`` (it holds for a walker:
Transition-hold). Constraints: each boarding by its latest boarding time, each arrival
at a dropoff by its deadline; for a new request that deadline is ``time + T_total + tt(m_p, m_d)``
with ``m_p`` the pickup point chosen on the route. Cost: the route's duration (driving plus
holds, i.e. ``c1 = c2 = 1``), from the time the vehicle can leave its node.

Search (:func:`route_search`): a depth-first search over stop orders, which for each order prefix
runs one layer of the paper's Algorithm 1 on the layered DAG of meeting points (root = the
vehicle, one layer per stop, zero-cost sink): for every meeting point of the new layer the
cheapest feasible label over the previous layer, where checkConstraints adds the hold for a walker
and checks the deadlines against the label's own path. The DAG's layers are shared between all
orders with the same prefix, so a prefix that no meeting point can serve cuts every order below
it, and a prefix whose earliest label is already later than the best complete route is cut too
(times only grow along a route). The search runs twice: first with the existing stops kept in
their order (the insertion heuristic, cheap), then over every order with that route's finish as
the bound to beat, so the full search prunes from its first step and, if its budget runs out,
the insertion route still stands. Modes: ``exhaustive`` reorders everything; ``insertion`` keeps
the existing stops in their order (the new stops go anywhere: the insertion heuristic for large
stop lists). A budget of layer expansions bounds the search; when it runs out the best route found
so far is returned (still feasible) and flagged.

Exactness: for RP (one point per stop) the search is a complete enumeration of orders with
pruning, hence exact. With meeting points, keeping one label per DAG node is the paper's
Algorithm 1, exact when the constraints at a node do not depend on the path; here a new
dropoff's deadline depends on which pickup point the path chose, so the paper's optimality
argument holds only when that deadline does not bind (the tests compare with brute force over
orders x meeting points accordingly). Every returned route is feasible: its constraints were
checked along that very path.
"""

from __future__ import annotations

import numpy as np

from starsplus._jitcache import njit
from starsplus.model.fleet import K_DROPOFF, K_PICKUP, K_ROAM, depart, pop_stop
from starsplus.model.layouts import ASSIGNED, I64
from starsplus.oracle.query import tt

INF = np.inf
# stop kinds in the stop table
T_PICKUP, T_DROPOFF = 0, 1


@njit(cache=True)
def route_search(t0, start, load0, cap, m, st_kind, st_pass, st_pre, st_seq, use_seq, st_lo, st_hi, st_latest,
                 st_new, st_base, first_fixed, c_node, c_ready, time_to, budget, n_new, bound, best_order, best_cand,
                 first_only):
    """Best route over the ``m`` stops of a stop table (or the first feasible one, ``first_only``).

    Parameters
    ----------
    t0 : float, s
        When the vehicle can leave ``start``.
    start, load0, cap : int
        Start node, passengers on board, capacity.
    st_kind, st_pass : (m,) int
        ``T_PICKUP`` / ``T_DROPOFF``; passengers boarding (+) or alighting (-).
    st_pre : (m,) int
        Stop that must come before (a dropoff's pickup), -1 for none.
    st_seq : (m,) int
        The existing stop just before in the current plan, -1 for none.
    use_seq : bool
        ``insertion`` mode: keep the existing stops in that order.
    st_lo, st_hi : (m,) int
        The stop's candidate points ``c_node[st_lo:st_hi]``, earliest departures ``c_ready``.
    st_latest : (m,) float, s
        Pickup: latest boarding; dropoff of an existing rider: latest arrival.
    st_new, st_base : (m,) int, float
        New request slot (0..n_new-1) of the stop or -1; a new dropoff's deadline is
        ``st_base + tt(m_p, m_d)``.
    first_fixed : bool
        The vehicle is holding at stop 0: it stays first.
    budget : int
        Most layer expansions.
    bound : float, s
        Only routes finishing before this absolute time count (an incumbent's finish, or inf).
    best_order, best_cand : (m,) int, out
        The best order (stop indices) and, per position, the chosen candidate index.
    first_only : bool
        Stop at the first complete route: whether any route is feasible, not the best one (the RR
        graph). The search is the same up to there, so the answer is the full search's.

    Returns
    -------
    (duration_s, expansions, truncated) : (float, int, bool)
        ``duration_s = inf`` when no route is feasible (or none beats ``bound``); the outputs are
        written only when one is found.
    """
    mc = 1
    for s in range(m):
        mc = max(mc, st_hi[s] - st_lo[s])
    lab_t = np.full((m + 1, mc), INF)  # departure time of the best label at (depth, candidate)
    lab_pred = np.full((m + 1, mc), -1, np.int64)
    lab_pn = np.full((m + 1, mc, max(n_new, 1)), -1, np.int64)  # the path's pickup point per new request
    order = np.full(m, -1, np.int64)
    nxt = np.zeros(m + 1, np.int64)  # next stop index to try at each depth
    load = np.zeros(m + 1, np.int64)
    used = np.zeros(m, np.bool_)
    best = bound
    found = False
    expansions = 0
    truncated = False
    load[0] = load0
    d = 0
    while d >= 0:
        if d == m:  # complete route: keep it if it is the best so far
            lo_l, hi_l = st_lo[order[m - 1]], st_hi[order[m - 1]]
            bc, bt = -1, INF
            for c in range(hi_l - lo_l):
                if lab_t[m, c] < bt:
                    bt, bc = lab_t[m, c], c
            if bt < best:
                best = bt
                found = True
                for q in range(m - 1, -1, -1):
                    best_order[q] = order[q]
                    best_cand[q] = st_lo[order[q]] + bc
                    bc = lab_pred[q + 1, bc]
                if first_only:
                    break
            d -= 1
            if d >= 0:
                used[order[d]] = False
            continue
        s = nxt[d]
        placed = False
        while s < m:
            cand_s = s
            s += 1
            if used[cand_s] or (d == 0 and first_fixed and cand_s != 0) or (d > 0 and first_fixed and cand_s == 0):
                continue
            if st_pre[cand_s] >= 0 and not used[st_pre[cand_s]]:
                continue
            if use_seq and st_seq[cand_s] >= 0 and not used[st_seq[cand_s]]:
                continue
            if load[d] + st_pass[cand_s] > cap:
                continue
            if expansions >= budget:
                truncated = True
                break
            expansions += 1
            # one layer of Algorithm 1: labels for every point of cand_s from the previous layer
            lo, hi = st_lo[cand_s], st_hi[cand_s]
            slot = st_new[cand_s]
            pickup = st_kind[cand_s] == T_PICKUP
            pre_slot = st_new[st_pre[cand_s]] if (not pickup and st_pre[cand_s] >= 0) else -1
            any_ok = False
            layer_min = INF
            if d > 0:
                plo, phi = st_lo[order[d - 1]], st_hi[order[d - 1]]
            for c in range(hi - lo):
                node = c_node[lo + c]
                bt = INF
                bu = -1
                n_prev = 1 if d == 0 else phi - plo
                for u in range(n_prev):
                    if d == 0:
                        tu, nu = t0, start
                    else:
                        tu = lab_t[d, u]
                        if tu == INF:
                            continue
                        nu = c_node[plo + u]
                    a = tu + tt(time_to, nu, node)
                    dep = max(a, c_ready[lo + c])
                    if pickup:
                        if dep > st_latest[cand_s]:
                            continue
                    elif pre_slot >= 0:
                        if a > st_base[cand_s] + tt(time_to, lab_pn[d, u, pre_slot], node):
                            continue
                    elif a > st_latest[cand_s]:
                        continue
                    if dep < bt:
                        bt, bu = dep, u
                lab_t[d + 1, c] = bt
                lab_pred[d + 1, c] = bu
                if bu >= 0:
                    any_ok = True
                    layer_min = min(layer_min, bt)
                    for k in range(n_new):
                        lab_pn[d + 1, c, k] = -1 if d == 0 else lab_pn[d, bu, k]
                    if pickup and slot >= 0:
                        lab_pn[d + 1, c, slot] = node
            if any_ok and layer_min < best:
                order[d] = cand_s
                used[cand_s] = True
                load[d + 1] = load[d] + st_pass[cand_s]
                nxt[d] = s
                nxt[d + 1] = 0
                d += 1
                placed = True
                break
        if truncated:
            break
        if not placed:
            d -= 1
            if d >= 0:
                used[order[d]] = False
    if not found:
        return INF, expansions, truncated
    return best - t0, expansions, truncated


@njit(cache=True)
def build_stops(cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node, s_kind, s_req, s_pass,
                s_earliest, s_latest, v, start, trip, k, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed,
                t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to, st, st_f, c_node,
                c_ready, c_walk):
    """Fill the stop table of vehicle ``v`` (``-1``: an empty hypothetical vehicle at ``start``) plus trip ``trip[:k]``.

    ``st`` (int, ``(7, M)``) rows: kind, passengers, pre, seq, lo, hi, new slot; ``st_f`` (float,
    ``(2, M)``) rows: latest, base. Candidate points go to ``c_node``/``c_ready``/``c_walk``.
    ``rq_fixed[r]`` (s) is NaN for a request whose points are chosen here from its meeting-point
    sets (ready at ``t_dec`` plus the walk); otherwise its points are fixed, ``rq_origin[r]`` and
    ``rq_dest[r]`` (a request re-assigned after its rider was told where to go: the caller passes
    the told points there), and its rider is ready at ``rq_fixed[r]`` (``c_walk`` 0: the walk is known).

    Returns ``(m, t0, start, load0, cap, first_fixed, plan_s, keep_order)``; ``m = -1`` when the vehicle's list
    holds stops the ILP does not reorder (shifts) or the table would not fit. ``plan_s`` is the
    duration of the vehicle's current plan (the baseline of the trip's added cost).
    """
    n = 0
    load0 = 0
    first_fixed = False
    t0 = t_dec
    cap = 0
    if v >= 0:
        cap = cap_all[v]
        start = loc_all[v]
        load0 = onboard_all[v]
        n = n_stops[v]
        if n > 0 and s_kind[v, 0] == K_ROAM:  # a rebalancing trip is dropped for a request
            n = 0
        t0 = max(t_loc_all[v], t_dec) if n == 0 else t_loc_all[v]
        first_fixed = n > 0 and arrived_all[v] == 1
    # the route must fit the vehicle's stop slots (dispatch.max_stops), not only the stop table
    if n + 2 * k > (s_node.shape[1] if v >= 0 else st.shape[1]) or n + 2 * k > st.shape[1]:
        return -1, t0, start, load0, cap, first_fixed, 0.0, False
    # insertion: 0 exhaustive, 1 insertion (existing order kept), >= 2 insertion above that many stops
    keep_order = insertion == 1 or (insertion >= 2 and n + 2 * k > insertion)
    nc = 0
    prev = start
    t = t0
    for q in range(n):
        kind = s_kind[v, q]
        if kind != K_PICKUP and kind != K_DROPOFF:  # only riders' stops are reordered
            return -1, t0, start, load0, cap, first_fixed, 0.0, False
        st[0, q] = T_PICKUP if kind == K_PICKUP else T_DROPOFF
        st[1, q] = s_pass[v, q]
        st[2, q] = -1
        if kind == K_DROPOFF:
            for q2 in range(q):
                if s_req[v, q2] == s_req[v, q] and s_kind[v, q2] == K_PICKUP:
                    st[2, q] = q2
        st[3, q] = q - 1
        st[4, q], st[5, q], st[6, q] = nc, nc + 1, -1
        st_f[0, q] = s_latest[v, q]
        st_f[1, q] = 0.0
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
        st[0, m], st[1, m], st[2, m], st[3, m], st[6, m] = T_PICKUP, rq_pas[r], -1, -1, j
        st[4, m] = nc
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
        st[5, m] = nc
        st_f[0, m], st_f[1, m] = lp, 0.0
        m += 1
        st[0, m], st[1, m], st[2, m], st[3, m], st[6, m] = T_DROPOFF, -rq_pas[r], m - 1, -1, j
        st[4, m] = nc
        d = rq_dest[r]
        if fixed:
            c_node[nc], c_ready[nc], c_walk[nc] = d, -INF, 0.0
            nc += 1
        else:
            for kd in range(mp_indptr[d], mp_indptr[d + 1]):
                c_node[nc], c_ready[nc], c_walk[nc] = mp_nodes[kd], -INF, mp_dist[kd]
                nc += 1
        st[5, m] = nc
        st_f[0, m], st_f[1, m] = INF, rq_time[r] + t_total
        m += 1
    return m, t0, start, load0, cap, first_fixed, plan, keep_order


@njit(cache=True)
def trip_route(cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node, s_kind, s_req, s_pass,
               s_earliest, s_latest, v, start, trip, k, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed,
               t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to, budget, cap_hyp, ws):
    """``travel(v, T)``: the best route's duration and its added duration over the current plan (s).

    ``ws`` is a :class:`Workspace` tuple (reused scratch); ``rq_fixed`` as in :func:`build_stops`
    (all NaN: every request's points free). Returns ``(duration_s, added_s, truncated)``; ``inf``
    when infeasible; the route stays in ``ws`` (order, cand) for :func:`apply_route`.
    """
    return _travel(cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node, s_kind, s_req, s_pass,
                   s_earliest, s_latest, v, start, trip, k, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed,
                   t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to, budget, cap_hyp, ws,
                   False)


@njit(cache=True)
def trip_feasible(cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node, s_kind, s_req, s_pass,
                  s_earliest, s_latest, v, start, trip, k, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed,
                  t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to, budget, cap_hyp, ws):
    """Whether :func:`trip_route` finds a route: the same search, stopped at its first complete route
    (the RR graph needs feasibility only; exact, since the search up to there is the same)."""
    dur, _, _ = _travel(cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node, s_kind, s_req,
                        s_pass, s_earliest, s_latest, v, start, trip, k, rq_origin, rq_dest, rq_pas, rq_latest_p,
                        rq_time, rq_fixed, t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, insertion,
                        time_to, budget, cap_hyp, ws, True)
    return dur < INF


@njit(cache=True)
def _travel(cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node, s_kind, s_req, s_pass,
            s_earliest, s_latest, v, start, trip, k, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed,
            t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to, budget, cap_hyp, ws,
            first_only):
    """:func:`trip_route`, or with ``first_only`` the first feasible route's (for :func:`trip_feasible`)."""
    st, st_f, c_node, c_ready, c_walk, order, cand, order2, cand2 = ws
    m, t0, start_, load0, cap, first_fixed, plan, keep_order = build_stops(
        cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node, s_kind, s_req, s_pass, s_earliest,
        s_latest, v, start, trip, k, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed, t_dec, t_total,
        walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to, st, st_f, c_node, c_ready, c_walk)
    if m < 0:
        return INF, INF, False
    if v < 0:
        cap = cap_hyp
    n_old = m - 2 * k
    # the existing order first (the insertion heuristic): cheap, and its route bounds the full search
    dur, _, trunc = route_search(t0, start_, load0, cap, m, st[0], st[1], st[2], st[3], n_old >= 2, st[4], st[5],
                                 st_f[0], st[6], st_f[1], first_fixed, c_node, c_ready, time_to, budget, k, INF,
                                 order, cand, first_only)
    if n_old >= 2 and not keep_order and not (first_only and dur < INF):
        dur2, _, trunc = route_search(t0, start_, load0, cap, m, st[0], st[1], st[2], st[3], False, st[4], st[5],
                                      st_f[0], st[6], st_f[1], first_fixed, c_node, c_ready, time_to, budget, k,
                                      t0 + dur, order2, cand2, first_only)
        if dur2 < dur:
            dur = dur2
            for q in range(m):
                order[q] = order2[q]
                cand[q] = cand2[q]
    return dur, dur - plan, trunc


@njit(cache=True)
def workspace(max_stops, max_trip, max_set):
    """Scratch arrays for :func:`trip_route` (one per thread): a stop table for ``max_stops`` existing
    stops plus ``max_trip`` new requests with meeting-point sets of up to ``max_set`` points."""
    mm = max_stops + 2 * max_trip
    nc = max_stops + 2 * max_trip * max_set
    return (np.empty((7, mm), np.int64), np.empty((2, mm)), np.empty(nc, np.int64), np.empty(nc), np.empty(nc),
            np.empty(mm, np.int64), np.empty(mm, np.int64), np.empty(mm, np.int64), np.empty(mm, np.int64))


@njit(cache=True)
def write_route(ws, trip, n, k, src_node, src_kind, src_req, src_pass, src_e, src_l, dst_node, dst_kind, dst_req,
                dst_pass, dst_e, dst_l, rq_time, t_total, time_to):
    """Write the route left in ``ws`` (``n`` old stops from the ``src_*`` rows, plus ``trip[:k]``) to ``dst_*``.

    ``src`` and ``dst`` may be the same row. A new dropoff is due by request time + T_total +
    the direct time between the route's pickup and dropoff points. Returns the number of stops.
    """
    st, st_f, c_node, c_ready, _, order, cand, _, _ = ws
    m = n + 2 * k
    old_node, old_kind, old_req = src_node[:n].copy(), src_kind[:n].copy(), src_req[:n].copy()
    old_pass, old_e, old_l = src_pass[:n].copy(), src_e[:n].copy(), src_l[:n].copy()
    pick_node = np.empty(max(k, 1), np.int64)
    for q in range(m):
        s = order[q]
        if st[0, s] == T_PICKUP and st[6, s] >= 0:
            pick_node[st[6, s]] = c_node[cand[q]]
    for q in range(m):
        s = order[q]
        c = cand[q]
        if s < n:
            dst_node[q], dst_kind[q], dst_req[q] = old_node[s], old_kind[s], old_req[s]
            dst_pass[q], dst_e[q], dst_l[q] = old_pass[s], old_e[s], old_l[s]
            continue
        j = st[6, s]
        r = trip[j]
        dst_node[q], dst_req[q], dst_pass[q] = c_node[c], r, st[1, s]
        if st[0, s] == T_PICKUP:
            dst_kind[q], dst_e[q], dst_l[q] = K_PICKUP, c_ready[c], st_f[0, s]
        else:
            dst_kind[q], dst_e[q] = K_DROPOFF, -INF
            dst_l[q] = rq_time[r] + t_total + tt(time_to, pick_node[j], c_node[c])
    return m


@njit(cache=True)
def apply_route(f, rq, v, trip, k, t_dec, t_total, ws, time_to):
    """Make the route left in ``ws`` by :func:`trip_route` vehicle ``v``'s stop list, and assign ``trip``."""
    c_node, c_walk, order, cand = ws[2], ws[4], ws[5], ws[6]
    n = f.n_stops[v]
    if n > 0 and f.s_kind[v, 0] == K_ROAM:
        depart(f, I64(v), t_dec)  # the rebalancing trip is overridden where the vehicle is now
        pop_stop(f, I64(v))
        n = 0
    elif n == 0 or order[0] != 0:
        depart(f, I64(v), t_dec)  # a new first stop: the vehicle turns at loc
    m = write_route(ws, trip, n, k, f.s_node[v], f.s_kind[v], f.s_req[v], f.s_pass[v], f.s_earliest[v],
                    f.s_latest[v], f.s_node[v], f.s_kind[v], f.s_req[v], f.s_pass[v], f.s_earliest[v],
                    f.s_latest[v], rq.time, t_total, time_to)
    f.n_stops[v] = m
    for q in range(m):
        if order[q] < n:
            continue
        r = f.s_req[v, q]
        c = cand[q]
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
