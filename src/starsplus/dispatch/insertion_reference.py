"""Plain-Python twins of the insertion kernel (:mod:`starsplus.dispatch.insertion`), for the tests.

:func:`best_insertion_reference` is the brute force over every ``(i, j)`` (``dispatch.insertion =
"exhaustive"``), :func:`joint_insertion_reference` the same from the capacity prune's ``i_cap`` on
(``"joint"``), :func:`paper_insertion_reference` the paper's two stages written out
(``"two-stage"``); all take :func:`starsplus.dispatch.insertion.best_insertion`'s arguments but
``paper``, and rebuild and re-simulate every candidate route in full, with none of the kernel's
pruning or shortcuts. :data:`REFERENCES` gives each by the kernel's code of its search.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from starsplus.model.fleet import K_DROPOFF, K_PICKUP, K_ROAM


def _simulate(route, start, board_time, direct, max_extra):
    """Simulate a stop list; return (drive, hold, board_times) or None if infeasible.

    ``route`` items: (node, kind, req, passengers, earliest, latest); req -1 marks the new request.
    """
    node, t, load, cap, time_to = start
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


def _reference_setup(f, v, time_to, t_now, direct, direct_od) -> tuple[int, list, tuple, int, np.ndarray] | None:
    """What both references need: ``(n, stops, start, imin, direct_ext)``, or None (the list is full).

    ``start``: ``(node, time, load, capacity, time_to)`` where the vehicle's plan begins.
    """
    n = int(f.n_stops[v])
    if n > 0 and f.s_kind[v, 0] == K_ROAM:
        n = 0
    if n + 2 > f.s_node.shape[1]:
        return None
    stops = [(int(f.s_node[v, k]), int(f.s_kind[v, k]), int(f.s_req[v, k]), int(f.s_pass[v, k]),
              float(f.s_earliest[v, k]), float(f.s_latest[v, k])) for k in range(n)]
    t0 = max(float(f.t_loc[v]), t_now) if n == 0 else float(f.t_loc[v])
    imin = 1 if (n > 0 and f.arrived[v] == 1) else 0
    start = (int(f.loc[v]), t0, int(f.onboard[v]), int(f.cap[v]), time_to)
    direct_ext = np.append(np.asarray(direct, dtype=np.float64), direct_od)  # index -1: new request
    return n, stops, start, imin, direct_ext


def _pricer(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p, max_extra, c1, c2, board_time,
            direct) -> tuple[int, int, np.ndarray, Callable[[int, int], tuple | None]] | None:
    """``(n, imin, loads, price)``, or None when the list is full. ``price(i, j)`` rebuilds the route
    with P before original stop ``i`` and D before ``j``, re-simulates it in full and returns
    ``(cost, i, j, boarding time)`` against the vehicle's current plan, or None if infeasible;
    ``loads[m]`` is the load before position ``m``."""
    setup = _reference_setup(f, v, time_to, t_now, direct, direct_od)
    if setup is None:
        return None
    n, stops, start, imin, direct_ext = setup
    old = _simulate(stops, start, board_time, direct_ext, max_extra)
    drive_old, hold_old = (old[0], old[1]) if old else (0.0, 0.0)
    pick = (o, K_PICKUP, -1, p, ready_p, latest_p)
    drop = (d, K_DROPOFF, -1, -p, -math.inf, latest_d)

    def price(i: int, j: int) -> tuple | None:
        res = _simulate(stops[:i] + [pick] + stops[i:j] + [drop] + stops[j:], start, board_time, direct_ext,
                        max_extra)
        return None if res is None else (c1 * (res[0] - drive_old) + c2 * (res[1] - hold_old), i, j, res[2][-1])

    loads = np.cumsum([int(f.onboard[v])] + [s[3] for s in stops])
    return n, imin, loads, price


def _cheapest(priced) -> tuple:
    """The first of the cheapest priced candidates (None for infeasible ones are skipped)."""
    best = (math.inf, -1, -1, math.inf)
    for res in priced:
        if res is not None and res[0] < best[0]:
            best = res
    return best


def best_insertion_reference(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p,
                             max_extra, c1, c2, board_time, direct):
    """Brute-force twin of :func:`best_insertion` with ``paper = 0`` (every ``(i, j)``, same result)."""
    got = _pricer(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p, max_extra, c1, c2,
                  board_time, direct)
    if got is None:
        return math.inf, -1, -1, math.inf
    n, imin, _, price = got
    return _cheapest(price(i, j) for i in range(imin, n + 1) for j in range(i, n + 1))


def _i_cap(loads: np.ndarray, n: int, p: int, cap: int) -> int:
    """The capacity prune: the first pickup index from which the group fits every later position."""
    return next((i for i in range(n + 1) if loads[i:].max() + p <= cap), n + 1)


def joint_insertion_reference(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p,
                              max_extra, c1, c2, board_time, direct):
    """Plain-Python twin of :func:`best_insertion` with ``paper = 2``: every ``(i, j)`` with ``i`` from
    the capacity prune's ``i_cap`` on, each route rebuilt and re-simulated in full."""
    got = _pricer(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p, max_extra, c1, c2,
                  board_time, direct)
    if got is None:
        return math.inf, -1, -1, math.inf
    n, imin, loads, price = got
    lo = max(imin, _i_cap(loads, n, p, int(f.cap[v]))) if n > 0 else imin
    return _cheapest(price(i, j) for i in range(lo, n + 1) for j in range(i, n + 1))


def paper_insertion_reference(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p,
                              max_extra, c1, c2, board_time, direct):
    """Plain-Python twin of :func:`best_insertion` with ``paper = 1``: the paper's rule, written out.

    Stage 1: D appended at the end; among the pickup indices from ``i_cap`` (the first index
    from which the load plus the group fits every later position), the cheapest feasible one;
    ties to the lowest index. Stage 2: that pickup index fixed, the cheapest feasible dropoff
    index (the end included); ties to the lowest index. Each candidate route is rebuilt and
    re-simulated in full.
    """
    got = _pricer(f, v, time_to, t_now, o, d, ready_p, latest_p, latest_d, direct_od, p, max_extra, c1, c2,
                  board_time, direct)
    if got is None:
        return math.inf, -1, -1, math.inf
    n, imin, loads, price = got
    i = _cheapest(price(i, n) for i in range(max(imin, _i_cap(loads, n, p, int(f.cap[v]))), n + 1))[1]
    if i < 0:
        return math.inf, -1, -1, math.inf
    return _cheapest(price(i, j) for j in range(i, n + 1))


#: each twin by the kernel's code of its search (:data:`starsplus.dispatch.insertion.SEARCHES`)
REFERENCES = {0: best_insertion_reference, 1: paper_insertion_reference, 2: joint_insertion_reference}
