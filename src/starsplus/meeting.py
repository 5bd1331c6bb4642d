"""Insertion with meeting points (RPMP): where the rider is picked up and dropped off.

The rider of a request from ``o`` to ``d`` may walk to a pickup point ``m_p`` in ``M_o`` and from
a dropoff point ``m_d`` in ``M_d`` (:mod:`starsplus.walking`). The rider starts walking when the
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

import numpy as np
from numba import njit

from .insertion import insertion_core
from .oracle import tt


@njit(cache=True)
def mp_insertion(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass, s_earliest, s_latest,
                 v, time_to, t_now, o, d, mp_indptr, mp_nodes, mp_dist, walk_speed, latest_p, dropoff_base,
                 p, max_extra, c1, c2, board_time, direct, scratch, exhaustive, t_start_lb):
    """Best (meeting points, insertion) of a request into vehicle ``v``.

    ``dropoff_base`` is request time + T_total: the dropoff at ``m_d`` is due by
    ``dropoff_base + tt(m_p, m_d)``.

    ``t_start_lb`` is when the vehicle can leave ``loc`` at the earliest; pickup points it cannot
    reach by ``latest_p`` even driving straight there are skipped without evaluation.

    Returns
    -------
    (cost, i, j, m_p, m_d, walk_p_m, walk_d_m); ``cost = inf`` when infeasible.
    """
    best = np.inf
    bi = bj = bmp = bmd = -1
    bwp = bwd = 0.0
    p0, p1 = mp_indptr[o], mp_indptr[o + 1]
    d0, d1 = mp_indptr[d], mp_indptr[d + 1]
    lv = loc[v]
    for kp in range(p0, p1):
        m_p = mp_nodes[kp]
        if t_start_lb + tt(time_to, lv, m_p) > latest_p:
            continue
        ready = t_now + mp_dist[kp] / walk_speed
        if ready > latest_p:
            break  # rows are sorted by distance: every later point is farther still
        kd_end = d1 if exhaustive else d0 + 1  # two-stage: the destination itself first
        for kd in range(d0, kd_end):
            ride = tt(time_to, m_p, mp_nodes[kd])
            cost, i, j, _ = insertion_core(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req,
                                           s_pass, s_earliest, s_latest, v, time_to, t_now, m_p, mp_nodes[kd],
                                           ready, latest_p, dropoff_base + ride, ride, p, max_extra, c1, c2,
                                           board_time, direct, scratch)
            if cost < best:
                best, bi, bj, bmp, bmd, bwp, bwd = cost, i, j, m_p, mp_nodes[kd], mp_dist[kp], mp_dist[kd]
    if exhaustive or best == np.inf or d1 - d0 <= 1:
        return best, bi, bj, bmp, bmd, bwp, bwd
    # stage 2: the pickup point fixed, the best dropoff point
    ready = t_now + bwp / walk_speed
    m_p = bmp
    for kd in range(d0 + 1, d1):
        ride = tt(time_to, m_p, mp_nodes[kd])
        cost, i, j, _ = insertion_core(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass,
                                       s_earliest, s_latest, v, time_to, t_now, m_p, mp_nodes[kd], ready,
                                       latest_p, dropoff_base + ride, ride, p, max_extra, c1, c2, board_time,
                                       direct, scratch)
        if cost < best:
            best, bi, bj, bmd, bwd = cost, i, j, mp_nodes[kd], mp_dist[kd]
    return best, bi, bj, bmp, bmd, bwp, bwd


def mp_insertion_reference(f, v, time_to, t_now, o, d, mp, walk_speed, latest_p, dropoff_base, p,
                           max_extra, c1, c2, board_time, direct, exhaustive):
    """Plain-Python twin of :func:`mp_insertion` on top of the brute-force insertion reference."""
    from .insertion import best_insertion_reference

    nodes_p, dist_p = mp.of(o)
    nodes_d, dist_d = mp.of(d)
    best = (np.inf, -1, -1, -1, -1, 0.0, 0.0)

    def try_pair(m_p, wp, m_d, wd):
        nonlocal best
        ready = t_now + wp / walk_speed
        ride = float(time_to[int(m_d), int(m_p)])
        cost, i, j, _ = best_insertion_reference(f, v, time_to, t_now, int(m_p), int(m_d), ready, latest_p,
                                                 dropoff_base + ride, ride, p, max_extra, c1, c2, board_time, direct)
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
