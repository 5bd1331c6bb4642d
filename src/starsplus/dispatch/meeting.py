"""Insertion with meeting points (RPMP): where the rider is picked up and dropped off.

The rider of a request from ``o`` to ``d`` may walk to a pickup point ``m_p`` in ``M_o`` and from
a dropoff point ``m_d`` in ``M_d`` (:mod:`starsplus.oracle.walking`). The rider starts walking when the
decision is taken (request time + C_run) and is ready at ``m_p`` after ``walk / S_p``; a vehicle
that arrives earlier holds there (Transition-hold), and that hold is part of the cost
``C = c1·δ + c2·t_hold``. The constraints are the RP ones on the vehicle's times: boarding by
request time + T_wait, dropoff by request time + direct(m_p, m_d) + T_total, where the direct
time is the rider's own shortest ride between the two points (so the in-vehicle delay
``t_extra = ride - direct(m_p, m_d)`` is never negative, and ``t_total = t_wait + t_extra``);
walks are bounded by D_w through the sets themselves and reported separately.

* ``two-stage`` (the paper): fix the dropoff at ``d`` and find the best ``m_p``; then, with that
  ``m_p``, find the best ``m_d``. ``O(|M_o| + |M_d|)`` insertions per vehicle. Since ``d`` is in
  ``M_d`` (0 m), the second stage is never worse than the first.
* ``exhaustive``: every pair, ``O(|M_o| |M_d|)``; never worse than two-stage (used to measure the
  heuristic's loss).

With ``D_w = 0`` the sets are ``{o}`` and ``{d}`` and this is exactly RP's insertion.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from starsplus._compile.cache import njit, njit_borrowing
from starsplus.dispatch.insertion import cost_bound, insert_pairs
from starsplus.dispatch.plans import SCRATCH_ROWS, Buffers, Riders, Rules, Stops, plan_of
from starsplus.model.layouts import I64
from starsplus.oracle.query import tt

# layout of the request scalars passed to meeting_insertion
ARG_NAMES = ("t_now", "latest_pickup", "dropoff_base", "walk_speed", "max_extra", "c1", "c2", "t_start_lb",
             "insertion_paper", "best_so_far", "ride_lb")
(A_T_NOW, A_LATEST_P, A_DROPOFF_BASE, A_WALK_SPEED, A_MAX_EXTRA, A_C1, A_C2, A_T_START_LB, A_PAPER, A_BEST,
 A_RIDE_LB) = range(len(ARG_NAMES))
N_ARGS = len(ARG_NAMES)


class Points(NamedTuple):
    """The meeting-point sets in CSR form, for the kernels (:class:`starsplus.oracle.walking.MeetingPoints`'s
    arrays): ``M_v = nodes[indptr[v]:indptr[v + 1]]``, each set sorted by walking distance, ``v`` itself first."""

    indptr: np.ndarray  # int64 (n + 1,)
    nodes: np.ndarray  # int32
    dist: np.ndarray | None  # float64, metres walked from v (the candidate search reads none: None there)


@njit(cache=True)
def search_buffers(max_stops, mp_indptr, exhaustive, walk_speed, max_extra, c1, c2, paper):
    """Scratch space for :func:`meeting_insertion`, made once per batch of requests.

    ``paper``: the insertion search's code (:data:`starsplus.dispatch.insertion.SEARCHES`), ``params[P_INSERTION]``. Returns ``(scratch, pairs,
    args)`` with the request-independent entries of ``args`` filled.

    Parameters
    ----------
    max_stops : int
        Stop slots per vehicle (``S``, ``f.s_node.shape[1]``).
    mp_indptr : int64 array (n + 1,)
        The meeting-point sets' CSR index (``Points.indptr``): the largest set sizes
        ``pairs``.
    exhaustive : bool
        Every (pickup point, dropoff point) pair: ``pairs`` has ``max |M|**2`` rows,
        else ``max |M|``.
    walk_speed : float, m/s
        The riders' walking speed.
    max_extra : float, s
        T_extra, the in-vehicle delay limit (inf: none).
    c1, c2 : float
        Weights of added driving time and added holding time.
    paper : int or float
        The insertion search (:data:`starsplus.dispatch.insertion.SEARCHES`).

    Returns
    -------
    (scratch, pairs, args) : (float64 array, float64 array, float64 array)
        The timetable's rows ``(SCRATCH_ROWS, max_stops + 1)``, the pairs of one
        vehicle ``(rows, 7)`` and the request's scalars ``(N_ARGS,)`` (``A_*``;
        ``best_so_far`` inf, ``ride_lb`` -inf), as :func:`meeting_insertion` takes them.
    """
    scratch = np.empty((SCRATCH_ROWS, max_stops + 1))
    max_set = np.int64(0)
    for o in range(mp_indptr.shape[0] - 1):  # a loop, not np.max of a difference: less to compile on a first run
        if mp_indptr[o + 1] - mp_indptr[o] > max_set:
            max_set = np.int64(mp_indptr[o + 1] - mp_indptr[o])
    pairs = np.empty((max_set * max_set if exhaustive else max_set, 7))
    args = np.empty(N_ARGS)
    args[A_WALK_SPEED] = walk_speed
    args[A_MAX_EXTRA] = max_extra
    args[A_C1] = c1
    args[A_C2] = c2
    args[A_PAPER] = paper
    args[A_BEST] = np.inf  # no vehicle is left out unless the caller sets these (the greedy dispatcher)
    args[A_RIDE_LB] = -np.inf
    return scratch, pairs, args


@njit_borrowing(cache=True)
def meeting_insertion(stops, riders, time_to, v, o, d, p, points, args, bufs, exhaustive):
    """Best (meeting points, insertion) of a request into vehicle ``v``.

    Parameters
    ----------
    stops : Stops
        The fleet's stop lists (:class:`starsplus.dispatch.plans.Stops`).
    riders : Riders
        Per request: boarding time and direct time (the T_extra re-check).
    time_to : oracle
        The travel times (:func:`starsplus.oracle.query.tt`).
    v : int
        The vehicle.
    o, d : int
        The request's origin and destination nodes.
    p : int
        Group size.
    points : Points
        The meeting-point sets.
    args : float64 (N_ARGS,)
        The request's scalars (``A_*``): decision time; latest boarding; ``dropoff_base`` =
        request time + T_total (the dropoff at ``m_d`` is due by ``dropoff_base + tt(m_p,
        m_d)``); walking speed (m/s); T_extra; c1, c2; ``t_start_lb``, when the vehicle can leave
        ``loc`` at the earliest (pickup points it cannot reach in time even driving straight there
        are skipped); the insertion search of each pair
        (:data:`starsplus.dispatch.insertion.SEARCHES`: 1 the two stages, 2 the joint search after
        the capacity prune, 0 every ``(i, j)``); ``best_so_far`` and ``ride_lb`` (the vehicle bound).
    bufs : Buffers
        Scratch space (:func:`search_buffers`): ``pairs`` is ``(max |M_o| * |M_d|, 7)`` for
        exhaustive, ``(max |M|, 7)`` else.
    exhaustive : bool
        Every (pickup point, dropoff point) pair, else the paper's two stages.

    Returns
    -------
    (cost, i, j, m_p, m_d, walk_p_m, walk_d_m); ``cost = inf`` when infeasible.
    """
    t_now, latest_p, dropoff_base = args[A_T_NOW], args[A_LATEST_P], args[A_DROPOFF_BASE]
    walk_speed, max_extra, c1, c2, t_start_lb = (args[A_WALK_SPEED], args[A_MAX_EXTRA], args[A_C1], args[A_C2],
                                                 args[A_T_START_LB])
    rules = Rules(max_extra, c1, c2, np.int64(args[A_PAPER]))
    mp_indptr, mp_nodes, mp_dist = points
    scratch, pairs = bufs
    p0, p1 = mp_indptr[o], mp_indptr[o + 1]
    d0, d1 = mp_indptr[d], mp_indptr[d + 1]
    lv = stops.loc[v]
    plan = plan_of(stops, v, time_to, t_now, scratch)
    n, t0, drive_old, hold_old = plan.n, plan.t0, plan.drive, plan.hold
    if n < 0:
        return np.inf, -1, -1, -1, -1, 0.0, 0.0
    # the cost bound of every pair at once, with ``ride_lb`` (s), a lower bound on the ride of any
    # pair: a vehicle that cannot beat ``best_so_far`` (the greedy dispatcher's best vehicle) is
    # left out, as it could not win (exact: ties are kept)
    if cost_bound(t_now + args[A_RIDE_LB], t0, drive_old, hold_old, c1, c2) > args[A_BEST]:
        return np.inf, -1, -1, -1, -1, 0.0, 0.0
    # stage 1 (or every pair): the pickup points the vehicle can reach in time, in set order
    k = I64(0)  # typed: a literal 0 here made numba compile insert_pairs once more, for npairs = 0
    kd_end = d1 if exhaustive else d0 + 1  # two-stage: the destination itself (first in M_d)
    for kp in range(p0, p1):
        ready = t_now + mp_dist[kp] / walk_speed
        if ready > latest_p:
            break  # rows are sorted by distance: every later point is farther still
        m_p = mp_nodes[kp]
        if t_start_lb + tt(time_to, lv, m_p) > latest_p:
            continue
        for kd in range(d0, kd_end):
            ride = tt(time_to, m_p, mp_nodes[kd])
            pairs[k, 0], pairs[k, 1], pairs[k, 2] = m_p, mp_nodes[kd], ready
            pairs[k, 3], pairs[k, 4], pairs[k, 5], pairs[k, 6] = dropoff_base + ride, ride, kp, kd
            k += 1
    cost, i, j, _, q = insert_pairs(stops, riders, rules, time_to, plan, bufs, k, latest_p, p)
    if q < 0:
        return np.inf, -1, -1, -1, -1, 0.0, 0.0
    # numba kernel: int and np.int64 unify there; mypy sees two types
    kp, kd = np.int64(pairs[q, 5]), np.int64(pairs[q, 6])  # type: ignore[assignment]
    if not exhaustive and d1 - d0 > 1:
        # stage 2: the best pickup point fixed, the best dropoff point
        m_p = mp_nodes[kp]
        ready = pairs[q, 2]
        # only the points that may beat stage 1: a pair whose cost bound (above) exceeds it cannot,
        # and stage 2 keeps a point only if it is strictly cheaper
        k = I64(0)
        for kd2 in range(d0 + 1, d1):
            ride = tt(time_to, m_p, mp_nodes[kd2])
            if cost_bound(ready + ride, t0, drive_old, hold_old, c1, c2) > cost:
                continue
            pairs[k, 0], pairs[k, 1], pairs[k, 2] = m_p, mp_nodes[kd2], ready
            pairs[k, 3], pairs[k, 4], pairs[k, 5], pairs[k, 6] = dropoff_base + ride, ride, kp, kd2
            k += 1
        cost2, i2, j2, q2 = np.inf, -1, -1, -1
        if k > 0:
            cost2, i2, j2, _, q2 = insert_pairs(stops, riders, rules, time_to, plan, bufs, k, latest_p, p)
        if cost2 < cost:
            # numba kernel: int and np.int64 unify there; mypy sees two types
            cost, i, j, kd = cost2, i2, j2, np.int64(pairs[q2, 6])  # type: ignore[assignment]
    return cost, i, j, mp_nodes[kp], mp_nodes[kd], mp_dist[kp], mp_dist[kd]


def mp_insertion(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass, s_earliest, s_latest,
                 v, time_to, o, d, mp_indptr, mp_nodes, mp_dist, p, board_time, direct, scratch, exhaustive, args,
                 pairs):
    """:func:`meeting_insertion` with its arrays one by one, from Python (``tests/test_meeting_points.py``
    calls it so): plain Python, not a kernel; it bundles them and calls the kernel."""
    return meeting_insertion(Stops(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass,
                                   s_earliest, s_latest), Riders(board_time, direct), time_to, v, o, d, p,
                             Points(mp_indptr, mp_nodes, mp_dist), args, Buffers(scratch, pairs), exhaustive)


def mp_insertion_reference(f, v, time_to, t_now, o, d, mp, walk_speed, latest_p, dropoff_base, p,
                           max_extra, c1, c2, board_time, direct, exhaustive, paper):
    """Plain-Python twin of :func:`meeting_insertion` on top of the insertion references (``paper``: the
    search's code, :data:`starsplus.dispatch.insertion.SEARCHES`)."""
    from starsplus.dispatch.insertion_reference import REFERENCES

    insertion = REFERENCES[int(paper)]

    nodes_p, dist_p = mp.of(o)
    nodes_d, dist_d = mp.of(d)
    best = (np.inf, -1, -1, -1, -1, 0.0, 0.0)

    def try_pair(m_p, wp, m_d, wd):
        nonlocal best
        ready = t_now + wp / walk_speed
        ride = float(time_to[int(m_d), int(m_p)])
        cost, i, j, _ = insertion(f, v, time_to, t_now, int(m_p), int(m_d), ready, latest_p, dropoff_base + ride,
                                  ride, p, max_extra, c1, c2, board_time, direct)
        if cost < best[0]:
            best = (cost, i, j, int(m_p), int(m_d), float(wp), float(wd))

    pairs_d = list(zip(nodes_d, dist_d)) if exhaustive else [(nodes_d[0], dist_d[0])]
    for m_p, wp in zip(nodes_p, dist_p):
        for m_d, wd in pairs_d:
            try_pair(m_p, wp, m_d, wd)
    if not exhaustive and best[0] < np.inf:
        m_p, wp = best[3], best[5]
        for m_d, wd in list(zip(nodes_d, dist_d))[1:]:
            try_pair(m_p, wp, m_d, wd)
    return best
