"""Re-assignment between batches (``ilp.reassign``; Alonso-Mora et al. 2017, section 'Assignment').

In each batch the requests assigned in earlier batches but not yet picked up join the batch's
requests: their stops are taken off their vehicle's stop list for the RV / RTV computation (on a
copy of the stop arrays), the ILP must assign each of them again, and each such vehicle keeps
its current plan (exactly its re-assignable requests) as an RTV edge, so the ILP stays feasible.

What is re-assignable, per vehicle: every pickup on its list, unless

* the vehicle is at that pickup already (its first stop, arrived: it is waiting for the rider),
* its list holds a stop that is not a rider's (a shift's end: the vehicle is going offline), or
* it holds more than :data:`~starsplus.dispatch.ilp.rtv.MAX_TRIP` such pickups (a trip key holds
  four requests): then all of them stay as they are.

A re-assigned rider keeps the points she was told (pickup and dropoff) and her ready time; with
meeting points she may be walking already, and another vehicle may take her only at that point.

Also here: the durations of the vehicles' plans (the ILP's costs of a vehicle without a new trip)
and what a vehicle whose requests all moved elsewhere does (it stops at the next node, idle).
"""

from __future__ import annotations

import numpy as np

from starsplus._compile.cache import njit
from starsplus.model.fleet import (
    K_DROPOFF,
    K_IDLE,
    K_PICKUP,
    K_ROAM,
    K_WAYPOINT,
    depart,
)
from starsplus.model.layouts import C_LOG_ROWS, I64
from starsplus.oracle.query import tt


@njit(cache=True)
def reassignable(f, max_k, out_req, out_home):
    """The requests batch re-assignment may move, grouped by vehicle (ascending), in stop order.

    Writes request indices to ``out_req`` and their vehicle to ``out_home``; returns how many.
    """
    k = 0
    for v in range(f.cap.shape[0]):
        n = f.n_stops[v]
        if n == 0 or f.active[v] == 0:
            continue
        cnt = 0
        ok = True
        for q in range(n):
            kind = f.s_kind[v, q]
            if kind != K_PICKUP and kind != K_DROPOFF:
                ok = False
                break
            if kind == K_PICKUP and not (q == 0 and f.arrived[v] == 1):
                cnt += 1
        if not ok or cnt == 0 or cnt > max_k:
            continue
        for q in range(n):
            if f.s_kind[v, q] == K_PICKUP and not (q == 0 and f.arrived[v] == 1):
                out_req[k] = f.s_req[v, q]
                out_home[k] = v
                k += 1
    return k


@njit(cache=True)
def take_off(plans, homes, is_old):
    """Remove the stops of the requests flagged in ``is_old`` from the lists of ``homes``, in place.

    Parameters
    ----------
    plans : Stops
        The vehicles' stop lists (:class:`starsplus.dispatch.plans.Stops`); ``n_stops`` and the
        ``s_*`` arrays ``(V, S)`` (``s_node``, ``s_kind``, ``s_req``, ``s_pass``, ``s_earliest`` and
        ``s_latest`` in s) are changed (the caller passes copies).
    homes : int array
        The vehicles to change.
    is_old : bool array (R,)
        Per request: its stops are taken off.
    """
    _, _, _, n_stops, _, _, s_node, s_kind, s_req, s_pass, s_earliest, s_latest = plans
    for v in homes:
        w = 0
        for q in range(n_stops[v]):
            r = s_req[v, q]
            if r >= 0 and is_old[r]:
                continue
            s_node[v, w], s_kind[v, w], s_req[v, w] = s_node[v, q], s_kind[v, q], s_req[v, q]
            s_pass[v, w], s_earliest[v, w], s_latest[v, w] = s_pass[v, q], s_earliest[v, q], s_latest[v, q]
            w += 1
        n_stops[v] = w


@njit(cache=True)
def plan_durations(plans, vehicles, t_dec, time_to, out):
    """Duration (s) of each vehicle's plan as it stands, from when it can leave ``loc`` (the
    baseline :func:`starsplus.dispatch.ilp.travel.build_stops` computes, the same way).

    Parameters
    ----------
    plans : Stops
        The vehicles' stop lists (:class:`starsplus.dispatch.plans.Stops`); ``loc``, ``t_loc``
        (s), ``n_stops``, ``s_node``, ``s_kind`` and ``s_earliest`` (s) are read.
    vehicles : int array (n,)
        The vehicles.
    t_dec : float, s
        The decision time (an idle vehicle leaves at ``max(t_loc, t_dec)``).
    time_to : TravelTimes
        The oracle.
    out : float64 array (n,)
        Receives the durations (s).
    """
    plan_costs(plans, vehicles, t_dec, time_to, -1.0, out)


@njit(cache=True)
def plan_costs(plans, vehicles, t_dec, time_to, t_total, out):
    """Each vehicle's plan as it stands: its duration (s, ``t_total < 0``, :func:`plan_durations`) or
    its riders' delay (``ilp.cost = "delay"``): the sum over its dropoffs of the arrival minus the
    earliest arrival the rider could have had, request time + direct time, read back from the
    dropoff's deadline as ``s_latest - t_total`` (every ILP dropoff is due by request time +
    ``t_total`` + direct time, :func:`~starsplus.dispatch.ilp.travel.write_route`).

    Parameters
    ----------
    plans, vehicles, t_dec, time_to, out
        As :func:`plan_durations` (``s_latest`` is read too).
    t_total : float, s
        T_total; negative: the durations instead.
    """
    loc, t_loc, n_stops, s_node, s_kind, s_earliest, s_latest = (plans.loc, plans.t_loc, plans.n_stops,
                                                                 plans.s_node, plans.s_kind, plans.s_earliest,
                                                                 plans.s_latest)
    for i in range(vehicles.shape[0]):
        v = vehicles[i]
        n = n_stops[v]
        if n > 0 and s_kind[v, 0] == K_ROAM:  # a rebalancing trip is not a plan: dropped for a request
            n = 0
        t0 = max(t_loc[v], t_dec) if n == 0 else t_loc[v]
        t = t0
        delay = 0.0
        prev = loc[v]
        for q in range(n):
            t = max(t + tt(time_to, prev, s_node[v, q]), s_earliest[v, q])
            if s_kind[v, q] == K_DROPOFF:
                delay += t - (s_latest[v, q] - t_total)
            prev = s_node[v, q]
        out[i] = t - t0 if t_total < 0 else delay


@njit(cache=True)
def find_keys(out_key, out_n, rows, keys, out_slot):
    """Slot of ``keys[i]`` among the trips of RTV row ``rows[i]`` (-1: not there, or no row)."""
    for i in range(rows.shape[0]):
        out_slot[i] = -1
        iv = rows[i]
        if iv < 0:
            continue
        for t in range(out_n[iv]):
            if out_key[iv, t] == keys[i]:
                out_slot[i] = t
                break


@njit(cache=True)
def write_lists(f, homes, plans, t_dec):
    """Give each vehicle of ``homes`` its list from ``plans`` (its requests taken off). Where the first
    stop changes, the vehicle turns at ``loc`` (a waypoint, as when a new request changes its first
    stop), so the stop log stays a chain of shortest paths.

    Parameters
    ----------
    f : Fleet
        The fleet, changed.
    homes : int array
        The vehicles.
    plans : Stops
        The lists to give them (:func:`take_off`'s): ``n_stops`` and the ``s_*`` arrays are read.
    t_dec : float, s
        When a vehicle turns.
    """
    _, _, _, n_stops, _, _, s_node, s_kind, s_req, s_pass, s_earliest, s_latest = plans
    for v in homes:
        n = n_stops[v]
        if n == 0 or s_node[v, 0] != f.s_node[v, 0]:
            depart(f, I64(v), t_dec)
        for q in range(n):
            f.s_node[v, q], f.s_kind[v, q], f.s_req[v, q] = s_node[v, q], s_kind[v, q], s_req[v, q]
            f.s_pass[v, q], f.s_earliest[v, q], f.s_latest[v, q] = s_pass[v, q], s_earliest[v, q], s_latest[v, q]
        f.n_stops[v] = n


@njit(cache=True)
def settle_emptied(f, homes):
    """A vehicle of ``homes`` left with no stop is idle where it stops next (``loc``, at ``t_loc``):
    its last log row becomes 'idle', departure unknown until it next leaves."""
    for v in homes:
        if f.n_stops[v] == 0:
            last = f.last_log[v]
            if f.log_kind[last] == K_WAYPOINT:
                f.log_kind[last] = K_IDLE
            f.log_dep[last] = np.nan


# RequestState fields that applying a trip changes
_RQ_FIELDS = ("status", "vehicle", "pickup_node", "dropoff_node", "ready", "walk_pickup_m", "walk_dropoff_m",
              "latest_dropoff", "direct")
_FLEET_FIELDS = ("n_stops", "t_loc", "last_log", "s_node", "s_kind", "s_req", "s_pass", "s_earliest", "s_latest")


def snapshot(f, rq, reqs: np.ndarray, stats: np.ndarray) -> dict:
    """What applying the batch's trips may change: the fleet's plans and log tail, the batch's
    requests, the dispatch counters (for :func:`rollback`)."""
    return {"fleet": {k: getattr(f, k).copy() for k in _FLEET_FIELDS}, "rows": int(f.counters[C_LOG_ROWS]),
            "last": f.last_log.copy(), "dep": f.log_dep[f.last_log].copy(), "kind": f.log_kind[f.last_log].copy(),
            "rq": {k: getattr(rq, k)[reqs].copy() for k in _RQ_FIELDS}, "reqs": reqs, "stats": stats.copy()}


def rollback(f, rq, stats: np.ndarray, snap: dict) -> None:
    """Undo everything since :func:`snapshot`: plans, log rows and departures, requests, counters."""
    for k, a in snap["fleet"].items():
        getattr(f, k)[...] = a
    f.log_dep[snap["last"]] = snap["dep"]
    f.log_kind[snap["last"]] = snap["kind"]
    f.counters[C_LOG_ROWS] = snap["rows"]
    for k, a in snap["rq"].items():
        getattr(rq, k)[snap["reqs"]] = a
    stats[...] = snap["stats"]
