"""STaRS+ greedy dispatcher: each request, in time order, goes to the vehicle with the cheapest insertion.

For request ``r`` issued at ``t`` the decision is taken at ``t + C_run`` (the paper's computation
delay, which therefore counts in the rider's wait). Candidates come from
:mod:`starsplus.dispatch.candidates`; each is evaluated with
:func:`starsplus.insertion.best_insertion`; ties go to the lowest vehicle id, so runs are
deterministic. A request nobody can serve is rejected at once, with the reason.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..fleet import ASSIGNED, K_DROPOFF, K_PICKUP, K_ROAM, REJECTED, depart, insert_stop, pop_stop
from ..insertion import insertion_core
from ..types import RejectReason
from .candidates import ST_EVALUATED, ST_INFEASIBLE, ST_NO_RANGE, ST_REQUESTS, ST_SERVED, find_candidates

# params (float64 array) layout shared by the dispatchers
P_CRUN, P_C1, P_C2, P_MAX_EXTRA, P_VMAX, P_WALK = range(6)
N_PARAMS = 6

R_NO_RANGE = int(RejectReason.NO_VEHICLE_IN_RANGE)
R_INFEASIBLE = int(RejectReason.NO_FEASIBLE_INSERTION)
R_CAPACITY = int(RejectReason.EXCEEDS_CAPACITY)


@njit(cache=True)
def apply_insertion(f, rq, v, i, j, r, t_now):
    """Insert request ``r``'s pickup at ``i`` and dropoff at ``j`` (original positions) into ``v``."""
    if f.n_stops[v] > 0 and f.s_kind[v, 0] == K_ROAM:
        depart(f, v, t_now)  # the rebalancing trip is overridden where the vehicle is now
        pop_stop(f, v)
    elif i == 0:
        depart(f, v, t_now)
    p = rq.pas[r]
    insert_stop(f, v, j, rq.dropoff_node[r], K_DROPOFF, r, -p, -np.inf, rq.latest_dropoff[r])
    insert_stop(f, v, i, rq.pickup_node[r], K_PICKUP, r, p, rq.ready[r], rq.latest_pickup[r])
    rq.status[r] = ASSIGNED
    rq.vehicle[r] = v


@njit(cache=True)
def reject(rq, r, reason):
    rq.status[r] = REJECTED
    rq.reason[r] = reason


@njit(cache=True)
def greedy_window(f, rq, time_to, next_hop_to, g_start, g_items, geom, node_x, node_y, lo, hi, t_grid,
                  params, stats, prune, cand):
    """Dispatch requests ``lo..hi-1`` one by one (the STaRS+ greedy strategy)."""
    crun, c1, c2, max_extra, vmax, walk = (params[P_CRUN], params[P_C1], params[P_C2], params[P_MAX_EXTRA],
                                           params[P_VMAX], params[P_WALK])
    max_cap = f.cap.max()
    scratch = np.empty((6, f.s_node.shape[1] + 1))
    # unpacked once: attribute access on a NamedTuple inside the loops costs atomic refcounting
    cap, loc, t_loc, n_stops, onboard, arrived = f.cap, f.loc, f.t_loc, f.n_stops, f.onboard, f.arrived
    s_node, s_kind, s_req, s_pass, s_earliest, s_latest = (f.s_node, f.s_kind, f.s_req, f.s_pass, f.s_earliest,
                                                            f.s_latest)
    board_time, direct, ready, lat_p, lat_d, pas = rq.board_time, rq.direct, rq.ready, rq.latest_pickup, \
        rq.latest_dropoff, rq.pas
    for r in range(lo, hi):
        stats[ST_REQUESTS] += 1
        p = pas[r]
        if p > max_cap:
            reject(rq, r, R_CAPACITY)
            continue
        t_now = rq.time[r] + crun
        o = rq.pickup_node[r]
        d = rq.dropoff_node[r]
        ready_r, lp, ld, direct_r = ready[r], lat_p[r], lat_d[r], direct[r]
        cnt = find_candidates(f, rq, time_to, next_hop_to, g_start, g_items, geom, node_x, node_y, o, t_now,
                              lp, t_grid, vmax, walk, cand, stats, prune)
        best = np.inf
        bv, bi, bj = -1, -1, -1
        for k in range(cnt):
            v = cand[k]
            stats[ST_EVALUATED] += 1
            cost, i, j, _ = insertion_core(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass,
                                           s_earliest, s_latest, v, time_to, t_now, o, d, ready_r, lp, ld,
                                           direct_r, p, max_extra, c1, c2, board_time, direct, scratch)
            if cost < best or (cost == best and bv >= 0 and v < bv):
                best, bv, bi, bj = cost, v, i, j
        if bv >= 0:
            apply_insertion(f, rq, bv, bi, bj, r, t_now)
            stats[ST_SERVED] += 1
        elif cnt == 0:
            reject(rq, r, R_NO_RANGE)
            stats[ST_NO_RANGE] += 1
        else:
            reject(rq, r, R_INFEASIBLE)
            stats[ST_INFEASIBLE] += 1


class GreedyDispatcher:
    """The paper's STaRS+ (one request at a time, cheapest insertion)."""

    name = "stars+"

    def __init__(self, cfg) -> None:
        self.prune = bool(cfg.dispatch.pruning)

    def dispatch_window(self, sim, lo: int, hi: int, t_grid: float) -> None:
        g = sim.grid
        greedy_window(sim.fleet, sim.rq, sim.time_to, sim.next_hop_to, g.start, g.items, g.geom, sim.node_x,
                      sim.node_y, lo, hi, t_grid, sim.params, sim.stats, self.prune, sim.cand)


__all__ = ["GreedyDispatcher", "apply_insertion", "greedy_window", "K_PICKUP"]
