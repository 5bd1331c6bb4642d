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

from starsplus._jitcache import njit
from starsplus.dispatch.ilp.travel import (
    trip_feasible,
    trip_route,
    workspace,
    write_route,
)
from starsplus.model.fleet import K_ROAM
from starsplus.oracle.query import tt

MAX_TRIP = 4  # requests per trip the packed keys hold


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
def _virtual_row(max_stops):
    """A one-vehicle copy of the fleet arrays (``cap``, ``loc``, ... ``s_latest``), for a route in the making."""
    s = max_stops
    return (np.zeros(1, np.int32), np.zeros(1, np.int32), np.zeros(1), np.zeros(1, np.int32), np.zeros(1, np.int32),
            np.zeros(1, np.int8), np.zeros((1, s), np.int32), np.zeros((1, s), np.int8), np.zeros((1, s), np.int32),
            np.zeros((1, s), np.int32), np.zeros((1, s)), np.zeros((1, s)))


@njit(cache=True)
def _route_store(slab, max_stops):
    """Per-trip routes of one vehicle's slab: ``(stops, node, kind, req, pass, earliest, latest, plan)``;
    ``stops[t] = 0`` while trip ``t``'s route is not built yet, ``-1`` when it is infeasible."""
    s = max_stops
    return (np.zeros(slab, np.int64), np.empty((slab, s), np.int32), np.empty((slab, s), np.int8),
            np.empty((slab, s), np.int32), np.empty((slab, s), np.int32), np.empty((slab, s)), np.empty((slab, s)),
            np.empty(slab))


@njit(cache=True)
def _save(vrow, store, t):
    """Keep the virtual row's route as trip ``t``'s."""
    n = vrow[3][0]
    store[0][t] = n
    store[1][t, :n] = vrow[6][0, :n]
    store[2][t, :n] = vrow[7][0, :n]
    store[3][t, :n] = vrow[8][0, :n]
    store[4][t, :n] = vrow[9][0, :n]
    store[5][t, :n] = vrow[10][0, :n]
    store[6][t, :n] = vrow[11][0, :n]


@njit(cache=True)
def _load(vrow, store, t):
    """Put trip ``t``'s route back in the virtual row."""
    n = store[0][t]
    vrow[3][0] = n
    vrow[6][0, :n] = store[1][t, :n]
    vrow[7][0, :n] = store[2][t, :n]
    vrow[8][0, :n] = store[3][t, :n]
    vrow[9][0, :n] = store[4][t, :n]
    vrow[10][0, :n] = store[5][t, :n]
    vrow[11][0, :n] = store[6][t, :n]


@njit(cache=True)
def _chain_root(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass, s_earliest, s_latest,
                v, r, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed, t_dec, t_total, walk_speed,
                mp_indptr, mp_nodes, mp_dist, insertion, time_to, budget, ws, vrow, one):
    """First step of ``travel(v, T)`` by insertion along the trip: request ``r`` alone into vehicle
    ``v``'s list (the full search). Returns ``(duration_s, plan_s)``; when feasible its route is
    left in the virtual row ``vrow`` for the next members."""
    one[0] = r
    dur, added, _ = trip_route(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass,
                               s_earliest, s_latest, v, 0, one, 1, rq_origin, rq_dest, rq_pas, rq_latest_p,
                               rq_time, rq_fixed, t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist,
                               insertion, time_to, budget, 0, ws)
    if dur == np.inf:
        return dur, np.inf
    vcap, vloc, vt, vn, von, varr, vnode, vkind, vreq, vpass, ve, vl = vrow
    n_old = n_stops[v]
    if n_old > 0 and s_kind[v, 0] == K_ROAM:
        n_old = 0
    vcap[0], vloc[0], von[0] = cap[v], loc[v], onboard[v]
    vt[0] = t_loc[v] if n_old > 0 else max(t_loc[v], t_dec)
    varr[0] = arrived[v] if n_old > 0 else 0
    vn[0] = write_route(ws, one, n_old, 1, s_node[v], s_kind[v], s_req[v], s_pass[v], s_earliest[v], s_latest[v],
                        vnode[0], vkind[0], vreq[0], vpass[0], ve[0], vl[0], rq_time, t_total, time_to)
    return dur, dur - added


@njit(cache=True)
def _chain_step(vrow, r, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed, t_dec, t_total, walk_speed,
                mp_indptr, mp_nodes, mp_dist, time_to, budget, ws, one, keep):
    """Next step: request ``r`` inserted into the route in ``vrow``, the earlier stops kept in order.
    Returns the route's duration (s, ``inf`` if infeasible); with ``keep`` the new route replaces
    the one in ``vrow``."""
    vcap, vloc, vt, vn, von, varr, vnode, vkind, vreq, vpass, ve, vl = vrow
    one[0] = r
    dur, _, _ = trip_route(vcap, vloc, vt, vn, von, varr, vnode, vkind, vreq, vpass, ve, vl, 0, 0, one, 1,
                           rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed, t_dec, t_total,
                           walk_speed, mp_indptr, mp_nodes, mp_dist, 1, time_to, budget, 0, ws)
    if keep and dur < np.inf:
        vn[0] = write_route(ws, one, vn[0], 1, vnode[0], vkind[0], vreq[0], vpass[0], ve[0], vl[0], vnode[0],
                            vkind[0], vreq[0], vpass[0], ve[0], vl[0], rq_time, t_total, time_to)
    return dur


@njit(parallel=True, cache=True)
def rv_costs(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass, s_earliest, s_latest,
             reqs, cand_ptr, cand_veh, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed, t_dec, t_total,
             walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to, budget, max_set, out_cost):
    """Added route time of ``travel(v, {r})`` for every candidate pair (``inf``: infeasible)."""
    for i in prange(reqs.shape[0]):
        ws = workspace(s_node.shape[1], 1, max_set)
        trip = np.empty(1, np.int64)
        trip[0] = reqs[i]
        for e in range(cand_ptr[i], cand_ptr[i + 1]):
            _, added, _ = trip_route(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass,
                                     s_earliest, s_latest, cand_veh[e], 0, trip, 1, rq_origin, rq_dest, rq_pas,
                                     rq_latest_p, rq_time, rq_fixed, t_dec, t_total, walk_speed, mp_indptr, mp_nodes,
                                     mp_dist, insertion, time_to, budget, 0, ws)
            out_cost[e] = added


@njit(cache=True)
def shared_vehicle_pairs(vr_ptr, vr_req, n):
    """``need[i, j]``: batch requests ``i`` and ``j`` are both RV requests of some vehicle.

    ``vr_ptr, vr_req``: per vehicle its RV requests (CSR). The RTV search reads ``rr[i, j]`` only
    for two RV requests of the vehicle it extends trips for, so the RR graph is decided for these
    pairs alone: the same trips, without the pairs no vehicle could take together (at 3.5x most of
    the pairs that pass the distance bounds are a few kilometres apart and share no vehicle).
    """
    need = np.zeros((n, n), np.bool_)
    for iv in range(vr_ptr.shape[0] - 1):
        for e in range(vr_ptr[iv], vr_ptr[iv + 1]):
            for f in range(e + 1, vr_ptr[iv + 1]):
                need[vr_req[e], vr_req[f]] = True
                need[vr_req[f], vr_req[e]] = True
    return need


@njit(parallel=True, cache=True)
def rr_edges(reqs, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed, t_dec, t_total, walk_speed,
             mp_indptr, mp_nodes, mp_dist, time_to, budget, cap_hyp, max_set, max_stops, node_x, node_y, vmax, walk_m,
             need, rr):
    """``rr[i, j]``: a hypothetical vehicle at either origin can serve batch requests ``i`` and ``j``.

    Only the pairs with ``need[i, j]`` (:func:`shared_vehicle_pairs`) are decided; the others stay
    ``False``, which no trip reads.

    ``node_x, node_y`` (metres), ``vmax`` (m/s, the largest straight-line speed of any edge) and
    ``walk_m`` (D_w) give a great-circle bound checked before the oracle's: no vehicle covers
    more than ``vmax`` metres of straight line per second, and every pickup point of a request
    lies within ``walk_m`` of her origin (a fixed point is the origin itself), so a pair that
    fails it fails the oracle's check too (exact: the same edges, fewer lookups).
    """
    n = reqs.shape[0]
    dummy_i = np.zeros((1, 1), np.int32)
    dummy_k = np.zeros((1, 1), np.int8)
    dummy_f = np.zeros((1, 1))
    one_i = np.zeros(1, np.int32)
    one_k = np.zeros(1, np.int8)
    one_f = np.zeros(1)
    for i in prange(n):
        ws = workspace(max_stops, 2, max_set)
        trip = np.empty(2, np.int64)
        for j in range(i + 1, n):
            a, b = reqs[i], reqs[j]
            if not need[i, j] or rq_pas[a] + rq_pas[b] > cap_hyp:
                continue
            ok = False
            for first in range(2):
                s, t = (a, b) if first == 0 else (b, a)
                # cheap bound: from s's origin, some pickup point of t must be reachable in time
                reach = False
                o = rq_origin[t]
                fixed = not np.isnan(rq_fixed[t])
                radius = (rq_latest_p[t] - t_dec) * vmax + (0.0 if fixed else walk_m)
                dx = node_x[rq_origin[s]] - node_x[o]
                dy = node_y[rq_origin[s]] - node_y[o]
                if radius < 0.0 or dx * dx + dy * dy > radius * radius:
                    continue  # too far even in a straight line at v_max
                if fixed:  # her point is fixed: rq_origin[t] itself
                    reach = t_dec + tt(time_to, rq_origin[s], o) <= rq_latest_p[t]
                else:
                    for kp in range(mp_indptr[o], mp_indptr[o + 1]):
                        if t_dec + tt(time_to, rq_origin[s], mp_nodes[kp]) <= rq_latest_p[t]:
                            reach = True
                            break
                if not reach:
                    continue
                trip[0], trip[1] = s, t
                if trip_feasible(one_i, one_i, one_f, one_i, one_i, one_k, dummy_i, dummy_k, dummy_i, dummy_i,
                                 dummy_f, dummy_f, -1, rq_origin[s], trip, 2, rq_origin, rq_dest, rq_pas, rq_latest_p,
                                 rq_time, rq_fixed, t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, 0,
                                 time_to, budget, cap_hyp, ws):
                    ok = True
                    break
            rr[i, j] = ok
            rr[j, i] = ok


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
def rtv_trips(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass, s_earliest, s_latest,
              vehicles, vr_ptr, vr_req, vr_cost, rr, reqs, rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time,
              rq_fixed, t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to, budget,
              max_set, max_trip, max_calls, chain, out_key, out_cost, out_n, out_trunc):
    """Feasible trips of each vehicle (the RTV graph), into per-vehicle slabs ``out_key/out_cost``."""
    slab = out_key.shape[1]
    for iv in prange(vehicles.shape[0]):
        v = vehicles[iv]
        ws = workspace(s_node.shape[1], max_trip, max_set)
        vrow = _virtual_row(s_node.shape[1])
        store = _route_store(slab if chain else 1, s_node.shape[1])
        one = np.empty(1, np.int64)
        members = np.empty(MAX_TRIP, np.int64)
        sub = np.empty(MAX_TRIP, np.int64)
        trip = np.empty(MAX_TRIP, np.int64)
        n_t = 0
        for e in range(vr_ptr[iv], vr_ptr[iv + 1]):  # size 1: the RV edges
            if n_t < slab:
                one[0] = vr_req[e]  # the vehicle's scratch key, not a new array per edge
                out_key[iv, n_t] = pack(one, 1)
                out_cost[iv, n_t] = vr_cost[e]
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
                for e in range(vr_ptr[iv], vr_ptr[iv + 1]):
                    r = vr_req[e]
                    if r <= members[k - 1] or load + rq_pas[reqs[r]] > cap[v]:
                        continue
                    clique = True
                    for q in range(k):
                        if not rr[members[q], r]:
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
                        if store[0][t] == 0:
                            d1, plan = _chain_root(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind,
                                                   s_req, s_pass, s_earliest, s_latest, v, trip[0], rq_origin,
                                                   rq_dest, rq_pas, rq_latest_p, rq_time, rq_fixed, t_dec, t_total,
                                                   walk_speed, mp_indptr, mp_nodes, mp_dist, insertion, time_to,
                                                   budget, ws, vrow, one)
                            store[0][t] = -1
                            if d1 < np.inf:
                                _save(vrow, store, t)
                                store[7][t] = plan
                        added = np.inf
                        if store[0][t] > 0:
                            _load(vrow, store, t)
                            keep = k + 1 < max_trip
                            dur = _chain_step(vrow, trip[k], rq_origin, rq_dest, rq_pas, rq_latest_p, rq_time,
                                              rq_fixed, t_dec, t_total, walk_speed, mp_indptr, mp_nodes, mp_dist,
                                              time_to, budget, ws, one, keep)
                            if dur < np.inf:
                                added = dur - store[7][t]
                                if keep:
                                    _save(vrow, store, n_t)
                                    store[7][n_t] = store[7][t]
                    else:
                        _, added, _ = trip_route(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req,
                                                 s_pass, s_earliest, s_latest, v, 0, trip, k + 1, rq_origin, rq_dest,
                                                 rq_pas, rq_latest_p, rq_time, rq_fixed, t_dec, t_total, walk_speed,
                                                 mp_indptr, mp_nodes, mp_dist, insertion, time_to, budget, 0, ws)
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
