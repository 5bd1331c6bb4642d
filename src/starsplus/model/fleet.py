"""Vehicle and request state as arrays, the vehicle state machine, and the state-update kernel.

Layout (struct of arrays; ``V`` vehicles, ``S`` stop slots per vehicle, ``L`` log rows):

* ``Fleet``: per vehicle its capacity, the node it is committed to (``loc``) and the time it is
  (or was) there (``t_loc``), its stop list (``s_*`` arrays, ``V x S``), occupancy, the paper's
  state, and an append-only log of every stop it reached (``log_*``) that becomes
  ``stops.parquet``.
* ``RequestState``: per request the constraint windows and what happened to it.

Movement model: a vehicle drives node to node along shortest paths and can change its plan only at
a node, so ``(loc, t_loc)`` is the next node it will reach and when. The state of a vehicle is
brought up to date lazily (only when it is a candidate, and for all vehicles every rebalancing
interval), never for the whole fleet per request.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from starsplus._compile.cache import njit, njit_borrowing
from starsplus.model.layouts import (
    C_INVALID_TRANSITIONS,
    C_LOG_OVERFLOW,
    C_LOG_ROWS,
    DELIVERED,
    I64,
    N_COUNTERS,
    ONBOARD,
)
from starsplus.oracle.query import next_hop, path_length, tt
from starsplus.types import StopKind, VehicleState

# Integer constants for the kernels (numba reads module globals as compile-time constants).
K_START = int(StopKind.START)
K_PICKUP = int(StopKind.PICKUP)
K_DROPOFF = int(StopKind.DROPOFF)
K_ROAM = int(StopKind.ROAM)
K_DEACTIVATE = int(StopKind.DEACTIVATE)
K_WAYPOINT = int(StopKind.WAYPOINT)
K_IDLE = int(StopKind.IDLE)
K_WAIT_STOP = 7  # state-machine input only: the vehicle reached a pickup point and waits

FOR_HIRE = int(VehicleState.FOR_HIRE)
TRANSITION_HOLD = int(VehicleState.TRANSITION_HOLD)
FOR_SHARE = int(VehicleState.FOR_SHARE)


# The paper's transition table (Fig. 'transition table'); rows: state 1..3, columns: input kind.
# -1 marks the paper's '-' (impossible). Two completions the paper implies but does not print:
# For-share + Dropoff that empties the vehicle -> For-hire (handled in `transition`), and
# Transition-hold + Wait Stop (a second rider at the same point) -> Transition-hold.
_TABLE = np.full((4, 8), -1, dtype=np.int8)
_TABLE[FOR_HIRE, [K_IDLE, K_ROAM]] = FOR_HIRE
_TABLE[FOR_HIRE, [K_DEACTIVATE, K_WAIT_STOP]] = TRANSITION_HOLD
_TABLE[TRANSITION_HOLD, K_IDLE] = FOR_HIRE
_TABLE[TRANSITION_HOLD, K_PICKUP] = FOR_SHARE
_TABLE[TRANSITION_HOLD, K_WAIT_STOP] = TRANSITION_HOLD
_TABLE[FOR_SHARE, K_WAIT_STOP] = TRANSITION_HOLD
_TABLE[FOR_SHARE, [K_PICKUP, K_DROPOFF]] = FOR_SHARE
TRANSITIONS = _TABLE


class Fleet(NamedTuple):
    """The fleet as a struct of arrays: what the kernels read and change.

    Fields are per vehicle (``(V,)``), per planned stop (``s_*``, ``(V, S)``, the first ``n_stops[v]``
    valid), per row of the stop log (``log_*``, ``(L,)``), and ``counters`` (layout
    :data:`~starsplus.model.layouts.COUNTER_NAMES`). Times in seconds; nodes are node indices.
    """

    cap: np.ndarray  # int32 (V,)
    loc: np.ndarray  # int32 (V,) node the vehicle is at or committed to reach next
    t_loc: np.ndarray  # float64 (V,) s, when it is/was at loc
    n_stops: np.ndarray  # int32 (V,)
    onboard: np.ndarray  # int32 (V,) passengers on board
    state: np.ndarray  # int8 (V,) VehicleState
    arrived: np.ndarray  # int8 (V,) 1 while it is at its first stop, not yet departed
    active: np.ndarray  # int8 (V,) 1 while it accepts requests
    last_log: np.ndarray  # int64 (V,) its latest log row
    s_node: np.ndarray  # int32 (V, S)
    s_kind: np.ndarray  # int8 (V, S)
    s_req: np.ndarray  # int32 (V, S) request index, -1 for none
    s_pass: np.ndarray  # int32 (V, S) +boarding / -alighting passengers
    s_earliest: np.ndarray  # float64 (V, S) s, earliest departure (rider arrives / shift ends)
    s_latest: np.ndarray  # float64 (V, S) s, pickup: latest boarding; dropoff: latest arrival
    log_veh: np.ndarray  # int32 (L,)
    log_node: np.ndarray  # int32 (L,)
    log_arr: np.ndarray  # float64 (L,)
    log_dep: np.ndarray  # float64 (L,) NaN until the vehicle leaves
    log_kind: np.ndarray  # int8 (L,)
    log_req: np.ndarray  # int32 (L,)
    log_pass: np.ndarray  # int32 (L,)
    counters: np.ndarray  # int64 (N_COUNTERS,), layout COUNTER_NAMES (model.layouts)


class RequestState(NamedTuple):
    """The requests as a struct of arrays, one entry per request (``(R,)``), in request-time order.

    Times in seconds, walks in metres; ``status`` is a :class:`~starsplus.model.layouts.RequestStatus` code,
    ``reason`` a reject reason, ``vehicle`` the assigned vehicle.
    """

    time: np.ndarray  # float64 (R,) request time, s
    origin: np.ndarray  # int32
    dest: np.ndarray  # int32
    pas: np.ndarray  # int32 group size
    direct: np.ndarray  # float64 direct travel time origin -> destination, s
    pickup_node: np.ndarray  # int32 (RP: origin)
    dropoff_node: np.ndarray  # int32 (RP: destination)
    ready: np.ndarray  # float64 when the rider can board at pickup_node (RP: request time)
    latest_pickup: np.ndarray  # float64 latest boarding time: time + T_wait
    latest_dropoff: np.ndarray  # float64 latest dropoff: time + direct + T_total
    status: np.ndarray  # int8
    reason: np.ndarray  # int8 RejectReason
    vehicle: np.ndarray  # int32
    board_time: np.ndarray  # float64 NaN until boarded
    drop_time: np.ndarray  # float64 NaN until dropped off
    walk_pickup_m: np.ndarray  # float64 walk origin -> pickup point (0 in RP)
    walk_dropoff_m: np.ndarray  # float64 walk dropoff point -> destination


def new_fleet(capacity: np.ndarray, initial_node: np.ndarray, max_stops: int, log_rows: int) -> Fleet:
    """A fleet at t = 0, every vehicle For-hire and idle at its initial node (logged as 'start')."""
    v = int(capacity.shape[0])
    log_rows = max(int(log_rows), v + 16)
    f = Fleet(
        cap=np.asarray(capacity, dtype=np.int32).copy(),
        loc=np.asarray(initial_node, dtype=np.int32).copy(),
        t_loc=np.zeros(v), n_stops=np.zeros(v, np.int32), onboard=np.zeros(v, np.int32),
        state=np.full(v, FOR_HIRE, np.int8), arrived=np.zeros(v, np.int8), active=np.ones(v, np.int8),
        last_log=np.arange(v, dtype=np.int64),
        s_node=np.full((v, max_stops), -1, np.int32), s_kind=np.zeros((v, max_stops), np.int8),
        s_req=np.full((v, max_stops), -1, np.int32), s_pass=np.zeros((v, max_stops), np.int32),
        s_earliest=np.zeros((v, max_stops)), s_latest=np.zeros((v, max_stops)),
        log_veh=np.zeros(log_rows, np.int32), log_node=np.zeros(log_rows, np.int32),
        log_arr=np.zeros(log_rows), log_dep=np.full(log_rows, np.nan), log_kind=np.zeros(log_rows, np.int8),
        log_req=np.full(log_rows, -1, np.int32), log_pass=np.zeros(log_rows, np.int32),
        counters=np.zeros(N_COUNTERS, np.int64),
    )
    f.log_veh[:v] = np.arange(v)
    f.log_node[:v] = f.loc
    f.log_kind[:v] = K_START
    f.counters[C_LOG_ROWS] = v
    return f


def ensure_log_space(f: Fleet, rows_needed: int) -> Fleet:
    """Grow the log arrays (doubling) so that ``rows_needed`` more rows fit; returns the fleet."""
    used = int(f.counters[C_LOG_ROWS])
    size = f.log_veh.shape[0]
    if used + rows_needed <= size:
        return f
    new = max(2 * size, used + rows_needed + 1024)
    grown = {}
    for name in ("log_veh", "log_node", "log_arr", "log_dep", "log_kind", "log_req", "log_pass"):
        old = getattr(f, name)
        fill = np.nan if name == "log_dep" else (-1 if name == "log_req" else 0)
        arr = np.full(new, fill, dtype=old.dtype)
        arr[:size] = old
        grown[name] = arr
    return f._replace(**grown)


def new_requests(time_s, origin, dest, passengers, direct_s, max_wait_s: float,
                 max_total_delay_s: float) -> RequestState:
    """Request state; pickup/dropoff points and the ready time are set when a request is assigned."""
    k = int(np.asarray(time_s).shape[0])
    time_s = np.asarray(time_s, np.float64)
    direct_s = np.asarray(direct_s, np.float64)
    return RequestState(
        time=np.asarray(time_s, np.float64).copy(), origin=np.asarray(origin, np.int32).copy(),
        dest=np.asarray(dest, np.int32).copy(), pas=np.asarray(passengers, np.int32).copy(),
        direct=np.asarray(direct_s, np.float64).copy(),
        pickup_node=np.asarray(origin, np.int32).copy(), dropoff_node=np.asarray(dest, np.int32).copy(),
        ready=time_s.copy(), latest_pickup=time_s + max_wait_s,
        latest_dropoff=time_s + direct_s + max_total_delay_s, status=np.zeros(k, np.int8), reason=np.zeros(k, np.int8),
        vehicle=np.full(k, -1, np.int32), board_time=np.full(k, np.nan), drop_time=np.full(k, np.nan),
        walk_pickup_m=np.zeros(k), walk_dropoff_m=np.zeros(k),
    )


@njit_borrowing(cache=True)
def transition(state, stop_input, onboard_after):
    """Next vehicle state for a stop input (paper's table); -1 if the table forbids it."""
    nxt = TRANSITIONS[state, stop_input]
    if nxt == FOR_SHARE and onboard_after == 0:
        return FOR_HIRE  # the last rider left: no passenger on board is For-hire by definition
    return nxt


@njit_borrowing(cache=True)
def _set_state(f, v, stop_input):
    nxt = transition(f.state[v], stop_input, f.onboard[v])
    if nxt < 0:
        f.counters[C_INVALID_TRANSITIONS] += 1  # counted, asserted zero by the tests
    else:
        f.state[v] = nxt


@njit_borrowing(cache=True)
def log_row(f, v, node, kind, req, pas, t_arr, t_dep):
    """Append a row to the stop log and make it the vehicle's latest.

    Parameters
    ----------
    f : Fleet
        The fleet; the row ``counters[C_LOG_ROWS]`` of the ``log_*`` arrays is written,
        ``last_log[v]`` and the row count are set. When the log is full nothing is
        written and ``counters[C_LOG_OVERFLOW]`` counts the row.
    v : int
        The vehicle.
    node : int
        The node reached.
    kind : int
        The stop's kind (``K_*``, :class:`~starsplus.types.StopKind`).
    req : int
        The request, -1 for none.
    pas : int
        Passengers, +boarding / -alighting (0 for none).
    t_arr : float, s
        Arrival at ``node``.
    t_dep : float, s
        Departure from ``node``; NaN until the vehicle leaves (set then).
    """
    k = f.counters[C_LOG_ROWS]
    if k >= f.log_veh.shape[0]:
        f.counters[C_LOG_OVERFLOW] += 1  # never silently write past the log; the simulation raises on this
        return
    f.log_veh[k] = v
    f.log_node[k] = node
    f.log_kind[k] = kind
    f.log_req[k] = req
    f.log_pass[k] = pas
    f.log_arr[k] = t_arr
    f.log_dep[k] = t_dep
    f.last_log[v] = k
    f.counters[C_LOG_ROWS] = k + 1


@njit_borrowing(cache=True)
def pop_stop(f, v):
    """Remove vehicle ``v``'s first planned stop, shifting the others forward."""
    n = f.n_stops[v]
    for k in range(n - 1):
        f.s_node[v, k] = f.s_node[v, k + 1]
        f.s_kind[v, k] = f.s_kind[v, k + 1]
        f.s_req[v, k] = f.s_req[v, k + 1]
        f.s_pass[v, k] = f.s_pass[v, k + 1]
        f.s_earliest[v, k] = f.s_earliest[v, k + 1]
        f.s_latest[v, k] = f.s_latest[v, k + 1]
    f.n_stops[v] = n - 1


@njit_borrowing(cache=True)
def insert_stop(f, v, pos, node, kind, req, pas, earliest, latest):
    """Insert a stop at position ``pos`` of vehicle ``v``'s plan, shifting later stops back.

    Parameters
    ----------
    f
        The :class:`Fleet`.
    v, pos
        Vehicle index and position in its plan (``0 .. n_stops[v]``).
    node, kind, req, pas
        Stop node, ``K_*`` kind, request index (-1 for none) and passengers (+boarding, -alighting).
    earliest, latest
        Earliest departure and latest service time (seconds).
    """
    n = f.n_stops[v]
    for k in range(n, pos, -1):
        f.s_node[v, k] = f.s_node[v, k - 1]
        f.s_kind[v, k] = f.s_kind[v, k - 1]
        f.s_req[v, k] = f.s_req[v, k - 1]
        f.s_pass[v, k] = f.s_pass[v, k - 1]
        f.s_earliest[v, k] = f.s_earliest[v, k - 1]
        f.s_latest[v, k] = f.s_latest[v, k - 1]
    f.s_node[v, pos] = node
    f.s_kind[v, pos] = kind
    f.s_req[v, pos] = req
    f.s_pass[v, pos] = pas
    f.s_earliest[v, pos] = earliest
    f.s_latest[v, pos] = latest
    f.n_stops[v] = n + 1


@njit_borrowing(cache=True)
def _pending_deactivate(s_kind, v, n):
    for k in range(n):
        if s_kind[v, k] == K_DEACTIVATE:
            return 1
    return 0


@njit_borrowing(cache=True)
def advance(f, rq, time_to, next_hop_to, v, t):
    """Bring vehicle ``v`` up to time ``t``: move it node by node, serve the stops it reaches.

    Each reached stop is logged at arrival; its departure is logged when the vehicle leaves
    (boarding time for a pickup, end of the offline window for a deactivate stop).

    Parameters
    ----------
    f : Fleet
        The fleet; vehicle ``v``'s ``loc``, ``t_loc`` (s), stop list, ``onboard``,
        ``state``, ``arrived`` and ``active`` change, and the stops it reaches are
        logged (:func:`log_row`).
    rq : RequestState
        The riders served: ``board_time`` and ``drop_time`` (s) and ``status`` are set.
    time_to : oracle
        The travel times (:func:`starsplus.oracle.query.tt`).
    next_hop_to : oracle
        The next hops, from the same oracle (:func:`starsplus.oracle.query.next_hop`).
    v : int
        The vehicle.
    t : float, s
        The time to bring it up to (``inf``: to the end of its stop list).
    """
    n = f.n_stops[v]
    if n == 0 or f.t_loc[v] > t:
        return  # idle, or on its way to loc: nothing happens before t (the common case)
    # Local aliases: each attribute access on the Fleet tuple costs an atomic incref/decref.
    loc, t_loc, n_stops, arrived = f.loc, f.t_loc, f.n_stops, f.arrived
    s_node, s_kind, s_req, s_pass, s_earliest = f.s_node, f.s_kind, f.s_req, f.s_pass, f.s_earliest
    while True:
        n = n_stops[v]
        if n == 0:
            return
        node0 = s_node[v, 0]
        if loc[v] != node0:
            if t_loc[v] > t:
                return  # on its way to loc
            nh = next_hop(next_hop_to, node0, loc[v])
            t_loc[v] += tt(time_to, loc[v], node0) - tt(time_to, nh, node0)
            loc[v] = nh
            continue
        kind = s_kind[v, 0]
        req = s_req[v, 0]
        if arrived[v] == 0:
            if t_loc[v] > t:
                return  # still driving the last edge into the stop
            arrived[v] = 1
            log_row(f, I64(v), I64(node0), I64(kind), I64(req), I64(s_pass[v, 0]), t_loc[v], np.nan)
            if kind == K_PICKUP:
                _set_state(f, I64(v), I64(K_WAIT_STOP))
            elif kind == K_DROPOFF:
                f.onboard[v] += s_pass[v, 0]
                rq.drop_time[req] = t_loc[v]
                rq.status[req] = DELIVERED
                _set_state(f, I64(v), I64(K_DROPOFF))
            elif kind == K_ROAM:
                _set_state(f, I64(v), I64(K_IDLE))
            elif kind == K_DEACTIVATE:
                _set_state(f, I64(v), I64(K_DEACTIVATE))
        dep = max(t_loc[v], s_earliest[v, 0])
        if dep > t:
            return  # holding: waiting for a rider, or offline
        if kind == K_PICKUP:
            f.onboard[v] += s_pass[v, 0]
            rq.board_time[req] = dep
            rq.status[req] = ONBOARD
            _set_state(f, I64(v), I64(K_PICKUP))
        elif kind == K_DEACTIVATE:
            _set_state(f, I64(v), I64(K_IDLE))
        pop_stop(f, I64(v))
        arrived[v] = 0
        t_loc[v] = dep
        if kind == K_DEACTIVATE:
            f.log_dep[f.last_log[v]] = dep  # the end of the offline window
            if _pending_deactivate(s_kind, v, n_stops[v]) == 0:
                f.active[v] = 1
            if n_stops[v] == 0:
                # back online but nothing to do: an 'idle' row carries the time it next leaves
                log_row(f, I64(v), I64(node0), I64(K_IDLE), I64(-1), I64(0), dep, np.nan)
        elif n_stops[v] > 0:
            f.log_dep[f.last_log[v]] = dep  # an idle vehicle's departure is set when it next leaves


@njit_borrowing(cache=True)
def advance_all(f, rq, time_to, next_hop_to, t):
    """Bring every vehicle up to time ``t`` (seconds) with :func:`advance`."""
    for v in range(f.cap.shape[0]):
        advance(f, rq, time_to, next_hop_to, I64(v), t)


@njit_borrowing(cache=True)
def depart(f, v, t_now):
    """The vehicle's plan changes at ``loc``: log a waypoint, or set its departure if it had not left.

    Returns the time the vehicle leaves ``loc`` on its new plan.
    """
    last = f.last_log[v]
    idle = f.n_stops[v] == 0 or f.s_kind[v, 0] == K_ROAM
    if f.log_node[last] == f.loc[v]:
        t_dep = max(f.t_loc[v], t_now) if idle else f.t_loc[v]
        f.log_dep[last] = t_dep
        f.t_loc[v] = t_dep
        return t_dep
    log_row(f, I64(v), I64(f.loc[v]), I64(K_WAYPOINT), I64(-1), I64(0), f.t_loc[v], f.t_loc[v])
    return f.t_loc[v]


@njit_borrowing(cache=True)
def assign_roam(f, v, node, t_now):
    """Send idle vehicle ``v`` to ``node`` (a rebalancing stop)."""
    depart(f, I64(v), t_now)
    insert_stop(f, I64(v), I64(0), I64(node), I64(K_ROAM), I64(-1), I64(0), -np.inf, np.inf)
    _set_state(f, I64(v), I64(K_ROAM))


@njit_borrowing(cache=True)
def assign_deactivate(f, v, until_s, t_now):
    """Take ``v`` offline: it stops accepting now, finishes its stops, then holds until ``until_s``.

    A vehicle already going offline (overlapping shifts) stays offline until the later end.
    """
    f.active[v] = 0
    n = f.n_stops[v]
    if n > 0 and f.s_kind[v, n - 1] == K_DEACTIVATE:
        f.s_earliest[v, n - 1] = max(f.s_earliest[v, n - 1], until_s)
        return
    if n == 0:
        node = f.loc[v]
        depart(f, I64(v), t_now)
    else:
        node = f.s_node[v, n - 1]
    insert_stop(f, I64(v), I64(f.n_stops[v]), I64(node), I64(K_DEACTIVATE), I64(-1), I64(0), until_s, np.inf)


@njit_borrowing(cache=True)
def finish(f, rq, time_to, next_hop_to):
    """Run every vehicle to the end of its stop list (after the last request)."""
    advance_all(f, rq, time_to, next_hop_to, np.inf)


@njit(cache=True)
def leg_lengths(next_hop_to, indptr, indices, length_m, veh, node, kind, pas, arr, dep, n_vehicles):
    """Per vehicle: distance, occupied distance, passenger distance, rebalancing distance (m), hold (s).

    Rows must be grouped by vehicle in driving order. Each leg between consecutive rows is a
    shortest path (the simulator logs a waypoint wherever a vehicle changed course).

    Parameters
    ----------
    next_hop_to : oracle
        The next hops (:func:`starsplus.oracle.query.next_hop`), for the legs' paths.
    indptr : int64 array (n + 1,)
        The network's CSR index: the out-edges of ``u`` are
        ``indices[indptr[u]:indptr[u + 1]]``.
    indices : int32 array (m,)
        The edges' heads.
    length_m : float64 array (m,)
        The edges' lengths (m).
    veh : int32 array (L,)
        Per log row (:func:`log_order`'s order) the vehicle (``log_veh``).
    node : int32 array (L,)
        The node (``log_node``).
    kind : int8 array (L,)
        The stop's kind (``K_*``, ``log_kind``).
    pas : int32 array (L,)
        Passengers, +boarding / -alighting (``log_pass``).
    arr : float64 array (L,), s
        Arrival (``log_arr``).
    dep : float64 array (L,), s
        Departure (``log_dep``), NaN where the vehicle has not left.
    n_vehicles : int
        ``V``, the rows of the result.

    Returns
    -------
    float64 array (n_vehicles, 5)
        Per vehicle: distance driven (m), distance with riders on board (m),
        passenger distance (passenger-metres), distance driven empty to a
        rebalancing stop (m) and hold at pickups (s).
    """
    out = np.zeros((n_vehicles, 5))
    onboard = 0
    for k in range(veh.shape[0]):
        v = veh[k]
        if k == 0 or veh[k - 1] != v:
            onboard = 0
        else:
            d = path_length(next_hop_to, indptr, indices, length_m, node[k - 1], node[k])
            out[v, 0] += d
            if onboard > 0:
                out[v, 1] += d
                out[v, 2] += d * onboard
            elif kind[k] == K_ROAM:
                out[v, 3] += d
        if kind[k] == K_PICKUP and dep[k] == dep[k]:
            out[v, 4] += dep[k] - arr[k]
        if kind[k] == K_PICKUP or kind[k] == K_DROPOFF:
            onboard += pas[k]
    return out


def log_order(f: Fleet) -> np.ndarray:
    """The permutation of the stop log's rows that groups them by vehicle, each in driving order."""
    n = int(f.counters[C_LOG_ROWS])
    return np.argsort(f.log_veh[:n], kind="stable")  # rows of one vehicle are logged in driving order


def vehicle_legs(f: Fleet, next_hop_to, indptr: np.ndarray, indices: np.ndarray, length_m: np.ndarray,
                 order: np.ndarray) -> np.ndarray:
    """:func:`leg_lengths` of every vehicle's logged route, ``order`` from :func:`log_order`."""
    n = order.shape[0]
    sel = lambda a: a[:n][order]  # noqa: E731
    return leg_lengths(next_hop_to, indptr, indices, length_m, sel(f.log_veh), sel(f.log_node), sel(f.log_kind),
                       sel(f.log_pass), sel(f.log_arr), sel(f.log_dep), f.cap.shape[0])
