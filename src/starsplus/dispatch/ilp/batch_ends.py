"""The ILP's kernels at either end of a batch, where it reads and changes the fleet: the candidate
vehicles of the batch's requests (:func:`collect_candidates`, the other dispatchers' search) and the
chosen trips given to their vehicles (:func:`apply_trips`). The dispatcher is
:mod:`starsplus.dispatch.ilp.dispatcher`.
"""

from __future__ import annotations

import numpy as np

from starsplus._compile.cache import njit
from starsplus.dispatch.candidates import vehicles_in_reach
from starsplus.dispatch.greedy import R_CAPACITY, R_NO_RANGE
from starsplus.dispatch.ilp.rtv import MAX_TRIP, unpack
from starsplus.dispatch.ilp.travel import apply_route, trip_route, workspace
from starsplus.dispatch.plans import stops_of
from starsplus.model.layouts import (
    REJECTED,
    ST_EVALUATED,
    ST_NO_RANGE,
    ST_REQUESTS,
    ST_SERVED,
)


@njit(cache=True)
def collect_candidates(f, rq, roads, grid, points, reach, reqs, t_dec, stats, cand, out):
    """Candidate vehicles of each batch request; rejects what has none.

    Parameters
    ----------
    f : Fleet
        Candidates are brought up to ``t_dec``.
    rq : RequestState
        ``status``/``reason`` of a request without candidates are set.
    roads : Roads
        ``time_to``, ``next_hop_to`` (the oracle), ``node_x``, ``node_y`` (m).
    grid : Grid
        The vehicles by grid cell (``start``, ``items``, ``geom``), as they were at ``reach.t_grid``.
    points : Points
        The meeting-point sets (``indptr``, ``nodes``; ``dist`` is not read).
    reach : Reach
        ``prune``, ``t_grid`` (s), ``vmax`` (m/s), ``walk_m`` (D_w, m).
    reqs : int64 array (n,)
        The batch's (new) requests.
    t_dec : float, s
        The decision time.
    stats : int64 array
        Dispatch counters (``ST_*``), added to.
    cand : int32 array (V,)
        Scratch.
    out : Candidates
        Receives per request its candidates, CSR (``ptr`` (n + 1,), ``vehicle`` (n * V,) room).
    """
    out_ptr, out_veh = out
    rq_pas, rq_origin, rq_latest_p, rq_status, rq_reason = rq.pas, rq.origin, rq.latest_pickup, rq.status, rq.reason
    max_cap = f.cap.max()
    k = 0
    out_ptr[0] = 0
    for i in range(reqs.shape[0]):
        r = reqs[i]
        stats[ST_REQUESTS] += 1
        if rq_pas[r] > max_cap:
            rq_status[r] = REJECTED
            rq_reason[r] = R_CAPACITY
        else:
            cnt = vehicles_in_reach(f, rq, roads, grid, points, reach, rq_origin[r], t_dec, rq_latest_p[r], cand,
                                    stats)
            if cnt == 0:
                rq_status[r] = REJECTED
                rq_reason[r] = R_NO_RANGE
                stats[ST_NO_RANGE] += 1
            for c in range(cnt):
                out_veh[k] = cand[c]
                k += 1
            stats[ST_EVALUATED] += cnt
        out_ptr[i + 1] = k


@njit(cache=True)
def apply_trips(f, rq, requests, keys, vehicles, reqs, roads, points, rules, search, stats):
    """Give each chosen trip (packed key of batch-local requests) to its vehicle; returns how many failed.

    The route is recomputed as the RTV graph computed it: the full search, or (``search.chain``)
    the same insertion steps, each applied to the vehicle before the next.

    Parameters
    ----------
    f : Fleet
        The vehicles' stop lists are changed.
    rq : RequestState
        The trips' requests are assigned (points, walks, times, vehicle).
    requests : Requests
        As the RTV graph had them: ``origin``, ``dest`` (a re-assigned request's told points),
        ``pas``, ``latest_pickup`` (s), ``time`` (s), ``fixed_ready`` (s, NaN: points free).
    keys : int64 array (E,)
        The chosen trips, packed (:func:`~starsplus.dispatch.ilp.rtv.pack`).
    vehicles : int64 array (E,)
        Each trip's vehicle.
    reqs : int64 array (n,)
        The batch's requests (a key's members index them).
    roads : Roads
        ``time_to`` (the oracle) is read.
    points : Points
        The meeting-point sets (``indptr``, ``nodes``, ``dist`` in m).
    rules : TravelRules
        ``t_dec`` (s), ``t_total`` (s), ``walk_speed`` (m/s), ``budget`` (layer expansions).
    search : TripSearch
        ``insertion``, ``max_set``, ``chain`` are read.
    stats : int64 array
        Dispatch counters; ``ST_SERVED`` is added to.
    """
    time_to = roads.time_to
    insertion, max_set, _, _, chain = search
    plans = stops_of(f)
    ws = workspace(f.s_node.shape[1], MAX_TRIP, max_set)
    members = np.empty(MAX_TRIP, np.int64)
    trip = np.empty(MAX_TRIP, np.int64)
    failed = 0
    for e in range(keys.shape[0]):
        k = unpack(keys[e], members)
        for q in range(k):
            trip[q] = reqs[members[q]]
        v = vehicles[e]
        steps = k if chain else 1
        for step in range(steps):
            part = trip[step:step + 1] if chain else trip[:k]
            mode = insertion if step == 0 else 1  # later chain steps keep the route so far in order
            dur, _, _ = trip_route(plans, v, part, part.shape[0], requests, points, time_to, rules, mode, ws)
            if dur == np.inf:
                failed += 1  # cannot happen: the RTV graph evaluated the same route on the same state
                break
            apply_route(f, rq, v, part, part.shape[0], rules, ws, time_to)
            stats[ST_SERVED] += part.shape[0]
    return failed
