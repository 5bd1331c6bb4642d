"""The insertion search: the cheapest way to add one request to one vehicle's stop list.

STaRS/STaRS+ insert a request's pickup ``P`` and dropoff ``D`` into the stop list ``S`` (``n``
stops) of a vehicle at positions ``i <= j`` (``P`` before original stop ``i``, ``D`` before
original stop ``j``), keeping the order of the existing stops. A candidate is feasible when, along
the new schedule, no group exceeds the capacity, every pickup boards by its latest boarding time
(request time + ``T_wait``), every dropoff arrives by its latest arrival (request time + direct
time + ``T_total``) and, when ``T_extra`` is set (``constraints.max_extra_s``), no in-vehicle delay
exceeds it. That includes the riders already on board or already assigned: their constraints are
re-checked with their stops shifted. Vehicles hold at a pickup until the rider is there
(``ready``), so the schedule is ``arrival = departure_prev + tt``, ``departure = max(arrival, ready)``.

Cost (paper): ``C = c1 * delta + c2 * t_hold`` with ``delta`` the added driving time and
``t_hold`` the added holding time over the whole stop list.

Three searches (``dispatch.insertion``), each a reading of the paper's sentences (its 'Sharing
Cost Estimation'): "The heuristic tries to find the best pair of indices for inserting the pickup
and dropoff of request r_i into vehicle v_j's stop list S_vj. Assuming the dropoff has been added
to the end of the stop list, the algorithm finds the index for which adding the pickup stop
imposes the minimal extra cost. To prune the search space for the optimal index, STaRS finds the
minimum index (in the stop list) after which the vehicle's capacity allows accommodation of the
new request. Next, it searches for the optimal pickup and dropoff index while maintaining the
global simulation constraints."

* ``two-stage``: the sentences as two stages. Stage 1: ``D`` at the end
  (``j = n``); ``i_cap`` is the least index from which the load plus the group fits the capacity
  at every later position (the new rider rides to the end); the pickup index ``i*`` is the
  cheapest feasible ``i`` in ``[i_cap, n]`` (ties: the lowest). Stage 2: ``i*`` fixed, the
  dropoff index ``j*`` is the cheapest feasible ``j`` in ``[i*, n]`` (ties: the lowest). Result
  ``(cost, i*, j*)``: ``O(n)`` candidates instead of ``O(n^2)``, and it can miss the optimum
  (``tests/test_insertion.py`` has hand-made cases). Stage 1's feasibility is every constraint
  of its candidate route ``S[:i] + P + S[i:] + D``, the new dropoff's deadline (and ``T_extra``)
  included: the paper is silent there, and we check it because stage 1 then picks an ``i*``
  that has at least one feasible dropoff index (``j = n``), so stage 2 only improves on a
  feasible plan, as the meeting points' two stages do. Leaving ``D``'s deadline to stage 2
  instead lets stage 1 pick an ``i*`` for which no ``j`` is feasible while another ``i`` had one:
  on the real Sunday (RP, 1000 vehicles) that variant served 95.17 % against 96.45 % with the
  check (and 95.11 % for ``exhaustive``).
* ``joint`` (the default: the reading closest to the paper's tables, ``starsplus experiment paper``):
  "the best pair of indices", searched jointly ("Next, it searches for the optimal
  pickup and dropoff index") over the pickup indices the capacity prune leaves: every ``(i, j)``
  with ``i >= i_cap`` (``i_cap`` as above), the cheapest feasible one (the earliest on ties).
  The prune assumes the new rider to the end of the list, so it can leave out a pickup before a
  full stretch whose dropoff comes before it (``exhaustive`` keeps those).
* ``exhaustive``: every ``(i, j)``, the cheapest feasible insertion (the earliest ``(i, j)`` on
  ties); never worse than the other two for this one request (not necessarily over a day).

Pruning of the ``(i, j)`` search, all exact (they follow from the triangle inequality and from
times only growing along a schedule): positions before which capacity is already full are
skipped; once ``P`` misses its deadline at position ``i`` every later ``i`` misses it too; once
``D`` or an existing stop between ``P`` and ``D`` misses its deadline (or the load between them
overflows) every later ``j`` does too; and the stops after the insertion stop being simulated as
soon as they are back on the original timetable; after the first, their legs are read off
the timetable. Stage 2 of ``two-stage`` is the same ``j`` loop for ``i*`` alone; stage 1 decides
each ``i`` in ``O(1)``: one comparison of the delay P causes at stop ``i`` with a suffix minimum
of the existing stops' slacks (plus the holds that absorb delay), computed once per vehicle
(with ``T_extra`` set, the stops after P are re-simulated instead).

:func:`best_insertion` is the entry point (``paper``: :data:`SEARCHES`) and :func:`insertion_core`
its kernel; its plain-Python twins, which rebuild and re-simulate each candidate route, are in
:mod:`starsplus.dispatch.insertion_reference`; the tests check that the kernel agrees with both.

The kernels take their arrays in the named bundles of :mod:`starsplus.dispatch.plans` (NamedTuples,
which numba passes as structs: the fleet's stop lists, the riders, the rules, a vehicle's plan, one
request's trip and the scratch space), and read a vehicle's current timetable through
:func:`~starsplus.dispatch.plans.plan_of`, once for many candidate positions. Each kernel unpacks
the bundles once, where it starts. The kernels called per candidate are compiled without
reference counting (:func:`starsplus._compile.cache.njit_borrowing`), so neither passing a bundle nor
reading its fields costs them the atomic incref/decref pairs that a NamedTuple's attribute access
costs in a kernel with it (``docs/benchmarks.md``).
"""

from __future__ import annotations

import numpy as np

from starsplus._compile.cache import njit, njit_borrowing
from starsplus.dispatch.plans import (
    SCRATCH_ROWS,
    Buffers,
    Riders,
    Rules,
    Trip,
    fleet_stops,
    plan_of,
)
from starsplus.model.fleet import K_DROPOFF, K_PICKUP
from starsplus.model.layouts import I64
from starsplus.oracle.query import tt

INF = np.inf
#: slack (s) of the exact bounds of the insertion and candidate searches: the oracle's times are exact
#: shortest-path sums (edge times are whole quanta of 2^-10 s), so the triangle inequality holds
#: exactly; the slack covers a rounding of the largest times should a sum ever pass float32's range
BOUND_SLACK_S = 0.01
#: the kernels' code of each ``dispatch.insertion`` search (their ``paper`` argument)
SEARCHES = {"exhaustive": 0, "two-stage": 1, "joint": 2}


@njit(cache=True, inline="always")  # scalars only: inlined, it costs nothing to call
def cost_bound(ready_plus_ride, t0, drive_old, hold_old, c1, c2):
    """A lower bound on the cost of any insertion whose dropoff cannot come before
    ``ready_plus_ride`` (s): the new plan ends no earlier (D after P, times only grow), so at least
    that much later than the old one, which ends at ``t0 + drive_old + hold_old``; of that delay,
    holds absorb at most ``hold_old``. Less :data:`BOUND_SLACK_S`, so a skip on it is exact.

    Parameters
    ----------
    ready_plus_ride : float, s
        A lower bound on the new dropoff's arrival (the rider's ready time at the
        pickup plus the direct ride, or a bound on both).
    t0 : float, s
        When the vehicle can leave ``loc`` (``Plan.t0``).
    drive_old, hold_old : float, s
        The current plan's total driving and holding (``Plan.drive``, ``Plan.hold``).
    c1, c2 : float
        Weights of added driving time and added holding time.

    Returns
    -------
    float
        The bound, in cost units (``c1`` and ``c2`` per second).
    """
    end = t0 + drive_old + hold_old
    return min(c1, c2) * (ready_plus_ride - end - BOUND_SLACK_S) - max(c2 - c1, 0.0) * hold_old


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


def best_insertion(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p,
                   max_extra, c1, c2, board_time, direct, paper):
    """Cheapest feasible insertion of a request into vehicle ``v`` (from Python).

    Bundles its arguments, allocates the scratch space and calls the kernel, :func:`insertion_core`;
    the dispatchers' loops call the kernels with bundles made once.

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
    paper : int
        The search (:data:`SEARCHES`): 1 the two stages, 2 the joint search after the capacity
        prune, 0 every ``(i, j)``.

    Returns
    -------
    (cost, i, j, t_board) : (float, int, int, float)
        ``cost = inf`` and ``i = j = -1`` when no insertion is feasible.
    """
    return insertion_core(fleet_stops(f), Riders(board_time, direct), Rules(max_extra, c1, c2, paper), time_to, v,
                          t_now, Trip(o, d, ready_p, latest_p, latest_d, direct_od, p),
                          np.empty((SCRATCH_ROWS, f.s_node.shape[1] + 1)))


@njit(cache=True)
def insertion_core(stops, riders, rules, time_to, v, t_now, trip, scratch):
    """The cheapest feasible insertion of one request into vehicle ``v``: :func:`best_insertion`'s kernel.

    Parameters
    ----------
    stops : Stops
        The fleet's stop lists.
    riders : Riders
        Per request: boarding time and direct time (the T_extra re-check).
    rules : Rules
        T_extra, the cost weights and the search.
    time_to : oracle
        The travel times (the matrix or the cover cache's arrays, :func:`starsplus.oracle.query.tt`).
    v : int
        The vehicle.
    t_now : float, s
        Decision time.
    trip : Trip
        The request's pickup and dropoff, their windows, its direct time and group size.
    scratch : float64 (SCRATCH_ROWS, S + 1)
        Scratch space.

    Returns
    -------
    (cost, i, j, t_board) : (float, int, int, float)
        ``cost = inf`` and ``i = j = -1`` when no insertion is feasible.
    """
    o, d, ready_p, latest_p, latest_d, direct_od, p = trip
    plan = plan_of(stops, v, time_to, t_now, scratch)
    pairs = np.empty((1, 5))
    pairs[0, 0], pairs[0, 1], pairs[0, 2], pairs[0, 3], pairs[0, 4] = o, d, ready_p, latest_d, direct_od
    cost, i, j, t_board, _ = insert_pairs(stops, riders, rules, time_to, plan, Buffers(scratch, pairs), I64(1),
                                          latest_p, p)
    return cost, i, j, t_board


@njit(cache=True, inline="always")  # inlined into both searches, like _paper_stage1
def _shift_stops(stops, riders, rules, time_to, plan, k0, node0, t_start, drive, hold, i, scratch):
    """Re-simulate original stops ``k0..n-1`` of ``plan`` after a new stop at ``node0`` left at ``t_start`` (s).

    The first leg is a lookup, the later ones are read off the timetable (a subtraction, not a
    random read of the matrix). Stops back on the original timetable end the walk: the rest is
    unchanged, and was feasible. ``drive`` and ``hold`` (s) are added to in the order of the walk,
    so every caller sums the same floats. Fills ``scratch[5, k]`` with the new departures (for
    :func:`_pickup_time_of`; ``i`` is the new pickup's position). Returns ``(feasible, drive,
    hold, departure from the last stop)``.
    """
    s_node_all, s_kind_all, s_req_all = stops.s_node, stops.s_kind, stops.s_req
    s_earliest_all, s_latest_all = stops.s_earliest, stops.s_latest
    board_time, direct = riders
    max_extra = rules.max_extra
    check_extra = max_extra < INF
    v, n, _, drive_old, hold_old = plan
    cn = node0
    ct = t_start
    for k in range(k0, n):
        node = s_node_all[v, k]
        lg = tt(time_to, cn, node) if k == k0 else scratch[3, k] - scratch[3, k - 1]
        a = ct + lg
        dd = max(a, s_earliest_all[v, k])
        if dd <= scratch[1, k]:
            drive += lg + (drive_old - scratch[3, k])
            hold += (dd - a) + (hold_old - scratch[4, k])
            return True, drive, hold, scratch[1, n - 1]
        kind = s_kind_all[v, k]
        if kind == K_PICKUP and dd > s_latest_all[v, k]:
            return False, drive, hold, ct
        if kind == K_DROPOFF:
            if a > s_latest_all[v, k]:
                return False, drive, hold, ct
            if check_extra:
                rq = s_req_all[v, k]
                pk = _pickup_time_of(s_req_all, s_kind_all, v, k, i, scratch, rq, board_time)
                if a - pk - direct[rq] > max_extra:
                    return False, drive, hold, ct
        scratch[5, k] = dd
        drive += lg
        hold += dd - a
        cn = node
        ct = dd
    return True, drive, hold, ct


@njit(cache=True, inline="always")  # inlined into insert_pairs: no call per pair
def _paper_stage1(stops, riders, rules, time_to, plan, trip, i_lo, scratch):
    """Stage 1 of the paper's heuristic: D at the end of the list, the cheapest pickup index ``i >= i_lo``.

    Feasible: every constraint of the route ``S[:i] + P + S[i:] + D``. P delays stop ``i`` by
    ``x`` (arrival); each later hold absorbs what it can of the delay, so stop ``k`` arrives
    ``max(0, x - holds from i to k - 1)`` late and its deadline holds iff ``x <= slack_k + holds
    before k - holds before i`` (one rule for pickups, whose deadline is on the departure, and
    dropoffs): ``scratch[6, i]``, the least ``slack_k + holds before k`` over ``k >= i``, decides
    every existing stop at once, and the end of the list moves by ``max(0, x - holds from i
    on)``. With T_extra the stops after P are re-simulated instead (an existing rider's ride
    depends on where its pickup is), up to where they are back on the original timetable, their
    legs read off the timetable. Returns ``(i*, cost, t_board)`` of ``(i*, n)``, ``i* = -1`` when
    none is feasible; ties to the lowest ``i``.
    """
    s_node_all = stops.s_node
    max_extra, c1, c2 = rules.max_extra, rules.c1, rules.c2
    v, n, t0, drive_old, hold_old = plan
    o, d, ready_p, direct_od = trip.o, trip.d, trip.ready, trip.direct
    latest_p, latest_d = trip.latest_pickup, trip.latest_dropoff
    loc = stops.loc[v]
    check_extra = max_extra < INF
    best = INF
    bi = -1
    bboard = INF
    leg_end = INF  # to D from the last stop (the same for every i < n), read once P is reachable
    leg_od = INF  # P to D
    i = i_lo - 1
    while i < n:
        i += 1
        if i == 0:
            pn, pt, pdrive, phold = loc, t0, 0.0, 0.0
        else:
            pn, pt, pdrive, phold = s_node_all[v, i - 1], scratch[1, i - 1], scratch[3, i - 1], scratch[4, i - 1]
        leg = tt(time_to, pn, o)
        aP = pt + leg
        dP = max(aP, ready_p)
        if dP > latest_p:
            break  # a later pickup position only arrives later
        if leg_end == INF:
            leg_od = tt(time_to, o, d)
            leg_end = tt(time_to, s_node_all[v, n - 1], d)
            if i < n and scratch[1, n - 1] + leg_end > latest_d:
                i = n - 1  # the list only ends later with P in it: D after it is late for every i < n
                continue
        if dP + leg_od > latest_d:
            break  # D, at best straight after P, is late: for every later i too
        cdrive = pdrive + leg
        chold = phold + (dP - aP)
        if i < n and not check_extra:
            lg = tt(time_to, o, s_node_all[v, i])
            x = dP + lg - scratch[0, i]  # how late stop i now arrives
            if x > scratch[6, i] - phold:
                continue  # an existing stop misses its deadline
            tail = hold_old - phold  # the holds from stop i on
            absorbed = min(max(x, 0.0), tail)
            aD = scratch[1, n - 1] + (max(x, 0.0) - absorbed) + leg_end
            if aD > latest_d:
                continue
            cost = c1 * (cdrive + lg + (drive_old - scratch[3, i]) + leg_end - drive_old) + c2 * (
                chold + tail - absorbed - hold_old)
            if cost < best:
                best = cost
                bi = i
                bboard = dP
            continue
        feasible, cdrive, chold, ct = _shift_stops(stops, riders, rules, time_to, plan, i, o, dP, cdrive, chold, i,
                                                   scratch)
        if not feasible:
            continue
        legd = leg_end if i < n else leg_od
        aD = ct + legd
        if aD > latest_d or (check_extra and aD - dP - direct_od > max_extra):
            continue
        cost = c1 * (cdrive + legd - drive_old) + c2 * (chold - hold_old)
        if cost < best:
            best = cost
            bi = i
            bboard = dP
    return bi, best, bboard


@njit_borrowing(cache=True)
def insert_pairs(stops, riders, rules, time_to, plan, bufs, npairs, latest_p, p):
    """Best positions, over several (pickup, dropoff) pairs, in the plan left by :func:`~starsplus.dispatch.plans.timetable`.

    Meeting points evaluate dozens of pairs per vehicle, in one call. Row 5 of ``bufs.scratch``
    receives the new departures of the stops between P and D, row 6 stage 1's slacks.

    Parameters
    ----------
    stops : Stops
        The fleet's stop lists.
    riders : Riders
        Per request: boarding time and direct time (the T_extra re-check).
    rules : Rules
        T_extra, the cost weights and the search (:data:`SEARCHES`, the module docstring): 0 every
        ``(i, j)``, 1 the two stages, 2 every ``(i, j)`` with ``i >= i_cap``.
    time_to : oracle
        The travel times (:func:`starsplus.oracle.query.tt`).
    plan : Plan
        The vehicle and its timetable (:func:`~starsplus.dispatch.plans.plan_of`, with ``bufs.scratch``).
    bufs : Buffers
        The scratch space and the pairs: ``pairs[q]`` = (pickup node, dropoff node, ready time at
        the pickup, latest dropoff, direct time between them) for ``q < npairs``.
    npairs : int
        How many pairs.
    latest_p : float, s
        Latest boarding time (the same at every pickup point).
    p : int
        Group size.

    Returns
    -------
    (cost, i, j, t_board, q) : (float, int, int, float, int)
        The cheapest insertion, ties to the lowest ``q``; ``cost = inf`` and ``q = -1`` when none is feasible.
    """
    cap_all, loc_all, onboard_all, arrived_all = stops.cap, stops.loc, stops.onboard, stops.arrived
    s_node_all, s_kind_all, s_req_all, s_pass_all = stops.s_node, stops.s_kind, stops.s_req, stops.s_pass
    s_earliest_all, s_latest_all = stops.s_earliest, stops.s_latest
    board_time, direct = riders
    max_extra, c1, c2, paper = rules
    v, n, t0, drive_old, hold_old = plan
    scratch, pairs = bufs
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
    two_stage = paper == 1
    if paper != 0 and n > 0:
        # i_cap: the first index from which the group fits at every later position, the new rider
        # riding to the end of the list (stage 1 puts D there)
        for m in range(n, -1, -1):
            if (onboard if m == 0 else scratch[2, m - 1]) + p > cap:
                imin = max(imin, m + 1)
                break
    if two_stage and n > 0:
        # stage 1's slack row: least (slack + holds before k) over the stops k >= i. A stop's
        # slack is how late it may arrive: latest - arrival, or its hold if larger (a delay its
        # hold absorbs is back on the timetable, which the j loop does not re-check either)
        scratch[6, n] = INF
        for k in range(n - 1, -1, -1):
            kind = s_kind_all[v, k]
            own = max(s_latest_all[v, k], scratch[1, k]) - scratch[0, k] if (kind == K_PICKUP or kind == K_DROPOFF) \
                else INF
            scratch[6, k] = min(scratch[6, k + 1], own + (scratch[4, k - 1] if k > 0 else 0.0))
    for q in range(npairs):
        o = np.int64(pairs[q, 0])
        d = np.int64(pairs[q, 1])
        ready_p = pairs[q, 2]
        latest_d = pairs[q, 3]
        direct_od = pairs[q, 4]
        if best < INF and cost_bound(ready_p + tt(time_to, o, d), t0, drive_old, hold_old, c1, c2) > best:
            continue  # a pair whose cost bound is above the best so far cannot win (exact)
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
        i_lo, i_hi = imin, n + 1
        istar, cost1, board1 = -1, INF, INF
        if two_stage:
            # stage 1: D at the end, the cheapest feasible pickup index i*; stage 2 is the j loop
            # below for i* alone, up to j = n - 1 (stage 1 priced (i*, n), taken after the loop)
            istar, cost1, board1 = _paper_stage1(stops, riders, rules, time_to, plan,
                                                 Trip(o, d, ready_p, latest_p, latest_d, direct_od, p), imin, scratch)
            if istar < 0:
                continue
            i_lo, i_hi = istar, (istar + 1 if istar < n else istar)
        for i in range(i_lo, i_hi):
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
                if two_stage and j == n:
                    break
                legd = tt(time_to, cn, d)
                aD = ct + legd
                if aD > latest_d:
                    break  # dropping off later only arrives later
                if check_extra and aD - dP - direct_od > max_extra:
                    break
                # suffix: original stops j..n-1 after D, the new rider gone
                feasible, sdrive, shold, _ = _shift_stops(stops, riders, rules, time_to, plan, j, d, aD, 0.0, 0.0, i,
                                                          scratch)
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
                lg = tt(time_to, cn, node) if j == i else scratch[3, j] - scratch[3, j - 1]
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
        if two_stage and cost1 < best:
            # (i*, n) last, as in the j order: a j < n of the same cost keeps the lower index
            best, bi, bj, bboard, bq = cost1, istar, n, board1, q
    return best, bi, bj, bboard, bq
