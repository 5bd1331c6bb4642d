"""The ILP's route search over a stop table (:func:`route_search`), and the riders' delay along a
route (:func:`route_delay`); :mod:`starsplus.dispatch.ilp.travel` builds the table and writes the
route back.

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

from starsplus._compile.cache import njit
from starsplus.dispatch.ilp.bundles import T_PICKUP
from starsplus.oracle.query import tt

INF = np.inf


@njit(cache=True)
def route_search(table, m, n_new, start, use_seq, time_to, budget, bound, out, first_only):
    """Best route over the first ``m`` stops of a stop table (or the first feasible one, ``first_only``).

    Parameters
    ----------
    table : StopTable
        The stops (``kind``, ``passengers``, ``pre``, ``seq``, ``lo``/``hi``, ``slot``, ``latest``
        and ``base`` in s) and their candidate points (``point_node``, ``point_ready`` in s), as
        :func:`starsplus.dispatch.ilp.travel.build_stops` wrote them.
    m, n_new : int
        Stops in the table; new requests (trip slots) among them.
    start : RouteStart
        ``t0`` (s, when the vehicle can leave), ``node``, ``load``, ``cap``, ``first_fixed`` (the
        vehicle is holding at stop 0: it stays first).
    use_seq : bool
        ``insertion`` mode: keep the existing stops in their order (``table.seq``).
    time_to : TravelTimes
        The oracle (:func:`starsplus.oracle.query.tt`).
    budget : int
        Most layer expansions.
    bound : float, s
        Only routes finishing before this absolute time count (an incumbent's finish, or inf).
    out : Route
        Receives the best route: per position the stop (``order``) and its point (``point``).
    first_only : bool
        Stop at the first complete route: whether any route is feasible, not the best one (the RR
        graph). The search is the same up to there, so the answer is the full search's.

    Returns
    -------
    (duration_s, expansions, truncated) : (float, int, bool)
        ``duration_s = inf`` when no route is feasible (or none beats ``bound``); ``out`` is
        written only when one is found.
    """
    st_kind, st_pass, st_pre, st_seq, st_lo, st_hi, st_slot, st_latest, st_base, c_node, c_ready, _ = table
    t0, start_node, load0, cap, first_fixed = start
    best_order, best_point = out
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
                    best_point[q] = st_lo[order[q]] + bc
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
            slot = st_slot[cand_s]
            pickup = st_kind[cand_s] == T_PICKUP
            pre_slot = st_slot[st_pre[cand_s]] if (not pickup and st_pre[cand_s] >= 0) else -1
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
                        tu, nu = t0, start_node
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
def route_delay(table, route, m, start, t_total, time_to, as_listed):
    """The riders' delay along a route (s, ``ilp.cost = "delay"``, Alonso-Mora et al.'s cost): the sum over
    its dropoffs of the arrival minus the earliest the rider could have arrived (request time + direct
    time between her points), as :func:`starsplus.dispatch.ilp.reassign.plan_costs` counts it.

    Parameters
    ----------
    table : StopTable
        The stops (:func:`~starsplus.dispatch.ilp.travel.build_stops`): a new dropoff's earliest arrival is ``base - t_total`` plus the
        direct time from its route's pickup point, an existing one's ``latest - t_total``.
    route : Route
        The stop order and points (:func:`route_search`); read unless ``as_listed``.
    m : int
        Stops in the route.
    start : RouteStart
        Where and when the vehicle leaves (``t0`` in s, ``node``).
    t_total : float, s
        T_total.
    time_to : TravelTimes
        The oracle.
    as_listed : bool
        The first ``m`` stops of the table in their order at their first point: the vehicle's current
        plan (its existing stops).
    """
    st_kind, _, _, _, st_lo, _, st_slot, st_latest, st_base, c_node, c_ready, _ = table
    order, point = route
    pick = np.full(max(m, 1), -1, np.int64)  # per trip slot, the pickup point the route chose
    t = start.t0
    prev = start.node
    delay = 0.0
    for q in range(m):
        s = q if as_listed else order[q]
        c = st_lo[s] if as_listed else point[q]
        node = c_node[c]
        a = t + tt(time_to, prev, node)
        t = max(a, c_ready[c])
        if st_kind[s] == T_PICKUP:
            if st_slot[s] >= 0:
                pick[st_slot[s]] = node
        elif st_slot[s] >= 0:
            delay += a - (st_base[s] - t_total + tt(time_to, pick[st_slot[s]], node))
        else:
            delay += a - (st_latest[s] - t_total)
        prev = node
    return delay

