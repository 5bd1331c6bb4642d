"""The insertion heuristic: the cheapest way to add one request to one vehicle's stop list.

STaRS/STaRS+ insert a request's pickup ``P`` and dropoff ``D`` into the stop list ``S`` of a
vehicle at positions ``i <= j`` (``P`` before original stop ``i``, ``D`` before original stop
``j``), keeping the order of the existing stops. A candidate is feasible when, along the new
schedule, no group exceeds the capacity, every pickup boards by its latest boarding time
(request time + ``T_wait``), every dropoff arrives by its latest arrival (request time + direct
time + ``T_total``) and, when ``T_extra`` is set, no in-vehicle delay exceeds it. That includes the
riders already on board or already assigned: their constraints are re-checked with their stops
shifted. Vehicles hold at a pickup until the rider is there (``ready``), so the schedule is
``arrival = departure_prev + tt``, ``departure = max(arrival, ready)``.

Cost (paper): ``C = c1 * delta + c2 * t_hold`` with ``delta`` the added driving time and
``t_hold`` the added holding time over the whole stop list.

Pruning of the ``(i, j)`` search, all exact (they follow from the triangle inequality and from
times only growing along a schedule): positions before which capacity is already full are
skipped; once ``P`` misses its deadline at position ``i`` every later ``i`` misses it too; once
``D`` or an existing stop between ``P`` and ``D`` misses its deadline (or the load between them
overflows) every later ``j`` does too; and the suffix after ``D`` stops being simulated as soon
as it is back on the original timetable.

:func:`best_insertion` is the numba kernel; :func:`best_insertion_reference` is its plain-Python
twin, a brute force over all ``(i, j)`` that rebuilds and re-simulates each candidate route; the
tests check that both agree.
"""

from __future__ import annotations

import math

import numpy as np

from starsplus._jitcache import njit
from starsplus.model.fleet import K_DROPOFF, K_PICKUP, K_ROAM
from starsplus.oracle.query import tt

INF = np.inf


@njit(cache=True)
def _pickup_time_of(s_req_all, s_kind_all, v, k, i, scratch, req, board_time):
    """New boarding time of the rider dropped at original stop ``k`` (for the T_extra check).

    ``scratch[1]`` holds the original departures, ``scratch[5]`` the new ones of the chain.
    """
    for q in range(k - 1, -1, -1):
        if s_req_all[v, q] == req and s_kind_all[v, q] == K_PICKUP:
            if q < i:
                return scratch[1, q]
            return scratch[5, q]
    return board_time[req]  # already on board


@njit(cache=True)
def best_insertion(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p,
                   max_extra, c1, c2, board_time, direct):
    """Cheapest feasible insertion of a request into vehicle ``v``.

    Allocates its scratch space; hot loops call :func:`best_insertion_scratch` with a reused one.

    Parameters
    ----------
    f : Fleet
    v : int
    time_to : float32 (n, n) oracle matrix
    t_now : float, s
        Decision time (request time + computation delay).
    o, d : int
        Pickup and dropoff nodes.
    ready_p : float, s
        When the rider can board at ``o``.
    latest_p, latest_d : float, s
        Latest boarding time at ``o``, latest arrival at ``d``.
    direct_od : float, s
        Direct travel time of the request (for ``max_extra``).
    p : int
        Group size.
    max_extra : float, s
        In-vehicle delay limit (``inf`` for none).
    c1, c2 : float
        Weights of added driving time and added hold time.
    board_time, direct : float64 arrays
        Per request: boarding time (NaN if not yet) and direct time, for re-checking ``max_extra``.

    Returns
    -------
    (cost, i, j, t_board) : (float, int, int, float)
        ``cost = inf`` and ``i = j = -1`` when no insertion is feasible.
    """
    return insertion_core(f.cap, f.loc, f.t_loc, f.n_stops, f.onboard, f.arrived, f.s_node, f.s_kind, f.s_req,
                          f.s_pass, f.s_earliest, f.s_latest, v, time_to, t_now, o, d, ready_p, latest_p, latest_d,
                          direct_od, p, max_extra, c1, c2, board_time, direct, np.empty((6, f.s_node.shape[1] + 1)))


@njit(cache=True)
def insertion_core(cap_all, loc_all, t_loc_all, n_stops, onboard_all, arrived_all, s_node_all, s_kind_all,
                   s_req_all, s_pass_all, s_earliest_all, s_latest_all, v, time_to, t_now, o, d, ready_p,
                   latest_p, latest_d, direct_od, p, max_extra, c1, c2, board_time, direct, scratch):
    """:func:`best_insertion` on the unpacked Fleet arrays, with caller-provided scratch ``(6, S + 1)``.

    The hot loops call this form: in numba every attribute access on a NamedTuple costs an
    atomic incref/decref pair, which cost more than the insertion itself when done per candidate.
    """
    n, t0, drive_old, hold_old = timetable(loc_all, t_loc_all, n_stops, onboard_all, s_node_all, s_kind_all,
                                           s_pass_all, s_earliest_all, v, time_to, t_now, scratch)
    pairs = np.empty((1, 5))
    pairs[0, 0], pairs[0, 1], pairs[0, 2], pairs[0, 3], pairs[0, 4] = o, d, ready_p, latest_d, direct_od
    cost, i, j, t_board, _ = insert_pairs(cap_all, loc_all, onboard_all, arrived_all, s_node_all, s_kind_all,
                                          s_req_all, s_pass_all, s_earliest_all, s_latest_all, v, time_to, n, t0,
                                          drive_old, hold_old, pairs, 1, latest_p, p, max_extra, c1, c2,
                                          board_time, direct, scratch)
    return cost, i, j, t_board


@njit(cache=True)
def timetable(loc_all, t_loc_all, n_stops, onboard_all, s_node_all, s_kind_all, s_pass_all, s_earliest_all, v,
              time_to, t_now, scratch):
    """The vehicle's current timetable, once for many insertions (meeting points try dozens).

    Returns ``(n, t0, drive, hold)``: the stops that count (a rebalancing trip does not; ``-1``
    when the stop list is full), when the vehicle can leave ``loc``, and the plan's total driving
    and holding. Fills scratch rows (indexed, never sliced: a view costs refcounting): 0 arrival,
    1 departure, 2 load after the stop, 3 and 4 cumulative driving and holding.
    """
    n = n_stops[v]
    if n > 0 and s_kind_all[v, 0] == K_ROAM:
        n = 0  # a rebalancing trip is dropped when a request comes
    if n + 2 > s_node_all.shape[1]:
        return -1, 0.0, 0.0, 0.0
    t0 = max(t_loc_all[v], t_now) if n == 0 else t_loc_all[v]
    prev = loc_all[v]
    t = t0
    load = onboard_all[v]
    drive = 0.0
    hold = 0.0
    for k in range(n):
        node = s_node_all[v, k]
        leg = tt(time_to, prev, node)
        a = t + leg
        dd = max(a, s_earliest_all[v, k])
        drive += leg
        hold += dd - a
        load += s_pass_all[v, k]
        scratch[0, k] = a
        scratch[1, k] = dd
        scratch[2, k] = load
        scratch[3, k] = drive
        scratch[4, k] = hold
        prev = node
        t = dd
    return n, t0, drive, hold


@njit(cache=True)
def insert_pairs(cap_all, loc_all, onboard_all, arrived_all, s_node_all, s_kind_all, s_req_all, s_pass_all,
                 s_earliest_all, s_latest_all, v, time_to, n, t0, drive_old, hold_old, pairs, npairs, latest_p, p,
                 max_extra, c1, c2, board_time, direct, scratch):
    """Best positions, over several (pickup, dropoff) pairs, in the timetable left by :func:`timetable`.

    ``pairs[q]`` = (pickup node, dropoff node, ready time at the pickup, latest dropoff, direct
    time between them) for ``q < npairs``; meeting points evaluate dozens of pairs per vehicle, and
    doing them in one call matters: numba increfs every array argument at each call, and that
    cost more than the insertion itself. Row 5 of ``scratch`` receives the new departures of the
    stops between P and D. Returns ``(cost, i, j, t_board, q)``, ties to the lowest ``q``.
    """
    best = INF
    bi = -1
    bj = -1
    bboard = INF
    bq = -1
    if n < 0:
        return best, bi, bj, bboard, bq
    cap = cap_all[v]
    loc = loc_all[v]
    onboard = onboard_all[v]
    check_extra = max_extra < INF
    imin = 1 if (n > 0 and arrived_all[v] == 1) else 0
    for q in range(npairs):
        o = np.int64(pairs[q, 0])
        d = np.int64(pairs[q, 1])
        ready_p = pairs[q, 2]
        latest_d = pairs[q, 3]
        direct_od = pairs[q, 4]
        if n == 0:
            # fast path, most candidates off-peak: an empty vehicle has only (i, j) = (0, 0)
            if onboard + p > cap:
                continue
            leg = tt(time_to, loc, o)
            aP = t0 + leg
            dP = max(aP, ready_p)
            legd = tt(time_to, o, d)
            aD = dP + legd
            if dP > latest_p or aD > latest_d or (check_extra and aD - dP - direct_od > max_extra):
                continue
            cost = c1 * (leg + legd) + c2 * (dP - aP)
            if cost < best:
                best, bi, bj, bboard, bq = cost, 0, 0, dP, q
            continue
        for i in range(imin, n + 1):
            if i == 0:
                pn, pt, pl, pdrive, phold = loc, t0, onboard, 0.0, 0.0
            else:
                pn, pt, pl = s_node_all[v, i - 1], scratch[1, i - 1], scratch[2, i - 1]
                pdrive, phold = scratch[3, i - 1], scratch[4, i - 1]
            if pl + p > cap:
                continue
            leg = tt(time_to, pn, o)
            aP = pt + leg
            dP = max(aP, ready_p)
            if dP > latest_p:
                break  # a later pickup position only arrives later
            # chain = P followed by original stops i..j-1, the new rider on board
            cn = o
            ct = dP
            cl = pl + p
            cdrive = pdrive + leg
            chold = phold + (dP - aP)
            for j in range(i, n + 1):
                legd = tt(time_to, cn, d)
                aD = ct + legd
                if aD > latest_d:
                    break  # dropping off later only arrives later
                if check_extra and aD - dP - direct_od > max_extra:
                    break
                # suffix: original stops j..n-1 after D, the new rider gone
                feasible = True
                sn = d
                st = aD
                sdrive = 0.0
                shold = 0.0
                for k in range(j, n):
                    node = s_node_all[v, k]
                    lg = tt(time_to, sn, node)
                    a = st + lg
                    dd = max(a, s_earliest_all[v, k])
                    if dd <= scratch[1, k]:
                        # back on the original timetable: the rest is unchanged (and was feasible)
                        sdrive += lg + (drive_old - scratch[3, k])
                        shold += (dd - a) + (hold_old - scratch[4, k])
                        # numba kernel: int and np.int64 unify there; mypy sees two types
                        sn = -1  # type: ignore[assignment]
                        break
                    kind = s_kind_all[v, k]
                    if kind == K_PICKUP and dd > s_latest_all[v, k]:
                        feasible = False
                        break
                    if kind == K_DROPOFF:
                        if a > s_latest_all[v, k]:
                            feasible = False
                            break
                        if check_extra:
                            rq = s_req_all[v, k]
                            pk = _pickup_time_of(s_req_all, s_kind_all, v, k, i, scratch, rq, board_time)
                            if a - pk - direct[rq] > max_extra:
                                feasible = False
                                break
                    scratch[5, k] = dd
                    sdrive += lg
                    shold += dd - a
                    sn = node
                    st = dd
                if feasible:
                    cost = c1 * (cdrive + legd + sdrive - drive_old) + c2 * (chold + shold - hold_old)
                    if cost < best:
                        best = cost
                        bi = i
                        bj = j
                        bboard = dP
                        bq = q
                if j == n:
                    break
                # extend the chain by original stop j (it now happens with the new rider on board)
                node = s_node_all[v, j]
                lg = tt(time_to, cn, node)
                a = ct + lg
                dd = max(a, s_earliest_all[v, j])
                kind = s_kind_all[v, j]
                cl += s_pass_all[v, j]
                if cl > cap:
                    break  # the load between P and D overflows for every later j
                if kind == K_PICKUP and dd > s_latest_all[v, j]:
                    break
                if kind == K_DROPOFF:
                    if a > s_latest_all[v, j]:
                        break
                    if check_extra:
                        rq = s_req_all[v, j]
                        pk = _pickup_time_of(s_req_all, s_kind_all, v, j, i, scratch, rq, board_time)
                        if a - pk - direct[rq] > max_extra:
                            break
                scratch[5, j] = dd
                cdrive += lg
                chold += dd - a
                cn = node
                ct = dd
    return best, bi, bj, bboard, bq


# ----------------------------------------------------------------------------------------------
# Plain-Python reference (brute force; the tests compare it with the kernel)


def _simulate(route, start_node, t0, onboard, cap, time_to, board_time, direct, max_extra):
    """Simulate a stop list; return (drive, hold, board_times) or None if infeasible.

    ``route`` items: (node, kind, req, passengers, earliest, latest); req -1 marks the new request.
    """
    node, t, load = start_node, t0, onboard
    drive = hold = 0.0
    boarded: dict[int, float] = {}
    for nd, kind, req, pas, earliest, latest in route:
        leg = float(time_to[nd, node])
        a = t + leg
        dd = max(a, earliest)
        load += pas
        if load > cap:
            return None
        if kind == K_PICKUP:
            if dd > latest:
                return None
            boarded[req] = dd
        elif kind == K_DROPOFF:
            if a > latest:
                return None
            if max_extra < math.inf:
                pk = boarded.get(req, board_time[req] if req >= 0 else math.nan)
                if a - pk - direct[req] > max_extra:
                    return None
        drive += leg
        hold += dd - a
        node, t = nd, dd
    return drive, hold, boarded


def best_insertion_reference(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p,
                             max_extra, c1, c2, board_time, direct):
    """Brute-force twin of :func:`best_insertion` (same arguments, same result)."""
    n = int(f.n_stops[v])
    if n > 0 and f.s_kind[v, 0] == K_ROAM:
        n = 0
    if n + 2 > f.s_node.shape[1]:
        return math.inf, -1, -1, math.inf
    stops = [(int(f.s_node[v, k]), int(f.s_kind[v, k]), int(f.s_req[v, k]), int(f.s_pass[v, k]),
              float(f.s_earliest[v, k]), float(f.s_latest[v, k])) for k in range(n)]
    t0 = max(float(f.t_loc[v]), t_now) if n == 0 else float(f.t_loc[v])
    imin = 1 if (n > 0 and f.arrived[v] == 1) else 0
    start = (int(f.loc[v]), t0, int(f.onboard[v]), int(f.cap[v]), time_to, board_time)
    direct_ext = np.append(np.asarray(direct, dtype=np.float64), direct_od)  # index -1: new request
    old = _simulate(stops, *start, direct_ext, max_extra)
    drive_old, hold_old = (old[0], old[1]) if old else (0.0, 0.0)
    best = (math.inf, -1, -1, math.inf)
    for i in range(imin, n + 1):
        for j in range(i, n + 1):
            route = stops[:i] + [(o, K_PICKUP, -1, p, ready_p, latest_p)] + stops[i:j] \
                + [(d, K_DROPOFF, -1, -p, -math.inf, latest_d)] + stops[j:]
            res = _simulate(route, *start, direct_ext, max_extra)
            if res is None:
                continue
            cost = c1 * (res[0] - drive_old) + c2 * (res[1] - hold_old)
            if cost < best[0]:
                best = (cost, i, j, res[2][-1])
    return best
