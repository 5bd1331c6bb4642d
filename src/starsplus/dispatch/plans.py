"""A vehicle's stop list as the insertion kernels read it: the named bundles and the timetable.

The kernels of :mod:`starsplus.dispatch.insertion`, :mod:`starsplus.dispatch.meeting`, the
dispatchers and the ILP take their arrays in a few named bundles (NamedTuples, which numba passes
as structs): :class:`Stops` (the fleet's stop lists), :class:`Riders` (what re-checking T_extra
reads), :class:`Rules` (the request-independent scalars), :class:`Plan` (a vehicle's timetable),
:class:`Trip` (one request's pickup and dropoff) and :class:`Buffers` (the scratch space).
:func:`timetable` (through :func:`plan_of`) simulates a vehicle's current plan once, into the
scratch rows the insertion search then reads for every candidate position.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from starsplus._compile.cache import njit, njit_borrowing
from starsplus.model.fleet import K_ROAM
from starsplus.model.layouts import I64
from starsplus.oracle.query import tt

#: rows of the insertion scratch space (see :func:`timetable` and
#: :func:`starsplus.dispatch.insertion.insert_pairs`)
SCRATCH_ROWS = 7


class Stops(NamedTuple):
    """What the insertion reads of the fleet: each vehicle's capacity, position and stop list.

    The :class:`~starsplus.model.fleet.Fleet` fields of the same names (:func:`stops_of`), ``V``
    vehicles of ``S`` stop slots; the first ``n_stops[v]`` stops of a vehicle are its plan.
    """

    cap: np.ndarray  # int32 (V,)
    loc: np.ndarray  # int32 (V,) node the vehicle is at or committed to reach next
    t_loc: np.ndarray  # float64 (V,) s, when it is/was at loc
    n_stops: np.ndarray  # int32 (V,)
    onboard: np.ndarray  # int32 (V,) passengers on board
    arrived: np.ndarray  # int8 (V,) 1 while it is at its first stop, not yet departed
    s_node: np.ndarray  # int32 (V, S)
    s_kind: np.ndarray  # int8 (V, S)
    s_req: np.ndarray  # int32 (V, S) request index, -1 for none
    s_pass: np.ndarray  # int32 (V, S) +boarding / -alighting passengers
    s_earliest: np.ndarray  # float64 (V, S) s, earliest departure
    s_latest: np.ndarray  # float64 (V, S) s, pickup: latest boarding; dropoff: latest arrival


class Riders(NamedTuple):
    """Per request, what re-checking the in-vehicle delay (T_extra) of the riders already assigned reads
    (the :class:`~starsplus.model.fleet.RequestState` fields of the same names)."""

    board_time: np.ndarray  # float64 (R,) s, NaN until boarded
    direct: np.ndarray  # float64 (R,) s, the rider's direct time


class Rules(NamedTuple):
    """The insertion's request-independent scalars."""

    max_extra: float  # s, T_extra, the in-vehicle delay limit (inf: none)
    c1: float  # weight of added driving time
    c2: float  # weight of added holding time
    paper: int | np.integer  # the search, :data:`SEARCHES`


class Trip(NamedTuple):
    """One request's pickup and dropoff, to insert (times in seconds)."""

    o: int | np.integer  # pickup node
    d: int | np.integer  # dropoff node
    ready: float  # when the rider can board at o
    latest_pickup: float  # latest boarding at o
    latest_dropoff: float  # latest arrival at d
    direct: float  # direct time o -> d (for T_extra)
    p: int | np.integer  # group size


class Plan(NamedTuple):
    """Vehicle ``v``'s plan as :func:`timetable` left it in the scratch rows (:func:`plan_of`)."""

    v: int | np.integer  # the vehicle
    n: int | np.integer  # the stops that count (a rebalancing trip does not); -1 when the stop list is full
    t0: float  # s, when the vehicle can leave loc
    drive: float  # s, the plan's total driving
    hold: float  # s, the plan's total holding


class Buffers(NamedTuple):
    """The insertion's scratch space, made once for many insertions."""

    scratch: np.ndarray  # float64 (SCRATCH_ROWS, S + 1): the timetable's rows (:func:`timetable`)
    pairs: np.ndarray  # float64 (rows, >= 5): the (pickup, dropoff) pairs of :func:`~starsplus.dispatch.insertion.insert_pairs`


def fleet_stops(f) -> Stops:
    """The :class:`Stops` of a :class:`~starsplus.model.fleet.Fleet`, in Python (kernels: :func:`stops_of`)."""
    return Stops(*(getattr(f, name) for name in Stops._fields))


@njit(cache=True, inline="always")
def stops_of(f):
    """The :class:`Stops` of a :class:`~starsplus.model.fleet.Fleet` (in a kernel, once where it starts)."""
    return Stops(f.cap, f.loc, f.t_loc, f.n_stops, f.onboard, f.arrived, f.s_node, f.s_kind, f.s_req, f.s_pass,
                 f.s_earliest, f.s_latest)



@njit_borrowing(cache=True)
def timetable(loc_all, t_loc_all, n_stops, onboard_all, s_node_all, s_kind_all, s_pass_all, s_earliest_all, v,
              time_to, t_now, scratch):
    """The vehicle's current timetable, once for many insertions (meeting points try dozens).

    Returns ``(n, t0, drive, hold)``: the stops that count (a rebalancing trip does not; ``-1``
    when the stop list is full), when the vehicle can leave ``loc``, and the plan's total driving
    and holding. Fills scratch rows (indexed, never sliced: a view costs refcounting): 0 arrival,
    1 departure, 2 load after the stop, 3 and 4 cumulative driving and holding. The kernels call
    it through :func:`plan_of`.

    Parameters
    ----------
    loc_all : int32 array (V,)
        The node each vehicle is at or committed to reach next (``Stops.loc``).
    t_loc_all : float64 array (V,), s
        When it is (or was) at ``loc``.
    n_stops : int32 array (V,)
        The stops of each plan.
    onboard_all : int32 array (V,)
        Passengers on board.
    s_node_all : int32 array (V, S)
        The stops' nodes; ``S``, the stop slots, makes a plan with fewer than two free
        slots full.
    s_kind_all : int8 array (V, S)
        The stops' kinds (``K_*``); a first ``K_ROAM`` stop does not count.
    s_pass_all : int32 array (V, S)
        Passengers, +boarding / -alighting.
    s_earliest_all : float64 array (V, S), s
        Earliest departure from each stop.
    v : int
        The vehicle.
    time_to : oracle
        The travel times (:func:`starsplus.oracle.query.tt`).
    t_now : float, s
        Decision time: a vehicle without stops that count leaves ``loc`` no earlier.
    scratch : float64 array (SCRATCH_ROWS, S + 1)
        Receives rows 0 to 4 for the stops ``k < n``: arrival and departure (s), load,
        cumulative driving and holding (s).

    Returns
    -------
    (n, t0, drive, hold) : (int, float, float, float)
        The stops that count (``-1`` when the list is full: ``scratch`` is not
        written), when the vehicle can leave ``loc`` (s), the plan's total driving and
        holding (s).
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


@njit_borrowing(cache=True, inline="always")  # inlined: no call in the callers' loops
def plan_of(stops, v, time_to, t_now, scratch):
    """Vehicle ``v``'s :class:`Plan` at ``t_now`` (s), its timetable in ``scratch`` (:func:`timetable`)."""
    n, t0, drive, hold = timetable(stops.loc, stops.t_loc, stops.n_stops, stops.onboard, stops.s_node, stops.s_kind,
                                   stops.s_pass, stops.s_earliest, v, time_to, t_now, scratch)
    return Plan(I64(v), I64(n), t0, drive, hold)

