"""The named bundles of arrays the ILP baseline's kernels take (numba-compatible ``NamedTuple``\\ s).

Besides the project's own (:class:`~starsplus.model.fleet.Fleet`, :class:`~starsplus.model.fleet.RequestState`,
the vehicles' stop lists :class:`~starsplus.dispatch.plans.Stops`, the meeting-point sets
:class:`~starsplus.dispatch.meeting.Points`, and the candidate search's
:class:`~starsplus.dispatch.candidates.Roads`, :class:`~starsplus.dispatch.candidates.Grid` and
:class:`~starsplus.dispatch.candidates.Reach`), the ILP's kernels take:

* what ``travel(v, T)`` reads of the requests (:class:`Requests`) and of the batch
  (:class:`TravelRules`), and its scratch (:class:`Workspace`: a :class:`StopTable` and two
  :class:`Route`\\ s; the start of a route, :class:`RouteStart`);
* the graphs of a batch: the candidates (:class:`Candidates`), the RV graph per vehicle
  (:class:`RvGraph`), the RTV graph's trips (:class:`RtvTrips`) and how they are searched
  (:class:`TripSearch`); the routes kept per trip by insertion along the trip (:class:`TripRoutes`).

A kernel unpacks a bundle once, where it starts, into local variables: in numba each access to a
field costs an atomic reference-count pair, too many inside a loop (docs/benchmarks.md).
Times are in seconds, distances in metres, nodes are node indices, requests request indices
(``R`` of the run) unless named batch-local (``n`` of the batch, an index into its ``reqs``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: stop kinds in a :class:`StopTable`
T_PICKUP, T_DROPOFF = 0, 1


class Requests(NamedTuple):
    """Per request (``(R,)``, by request index) what ``travel`` reads.

    The :class:`~starsplus.model.fleet.RequestState` fields of the same names, except for a request
    re-assigned from an earlier batch: its ``origin``/``dest`` are then the points she was told and
    ``fixed_ready`` her ready time there (NaN for every other request: its points are free, chosen
    from its meeting-point sets, ready at the decision time plus the walk).
    """

    origin: np.ndarray  # int32 (R,) node
    dest: np.ndarray  # int32 (R,) node
    pas: np.ndarray  # int32 (R,) group size
    latest_pickup: np.ndarray  # float64 (R,) s, latest boarding
    time: np.ndarray  # float64 (R,) s, request time
    fixed_ready: np.ndarray  # float64 (R,) s, NaN: the points are free


class TravelRules(NamedTuple):
    """The scalars of ``travel`` that are the same for every call of a batch."""

    t_dec: float  # s, the batch's decision time
    t_total: float  # s, T_total: a new dropoff is due by time + T_total + tt(pickup point, dropoff point)
    walk_speed: float  # m/s
    budget: int  # layer expansions one route search may make
    delay_cost: bool = False  # ilp.cost = "delay": a route costs its riders' delay, not its duration


class RouteStart(NamedTuple):
    """Where and when a route starts (:func:`~starsplus.dispatch.ilp.travel.build_stops`)."""

    t0: float  # s, when the vehicle can leave node
    node: int  # the vehicle's node (loc)
    load: int  # passengers on board
    cap: int  # seats
    first_fixed: bool  # the vehicle is holding at its first stop: it stays first


class StopTable(NamedTuple):
    """The stops of one ``travel`` call (``(M,)``: the vehicle's, then a pickup and a dropoff per request
    of the trip) and their candidate points (``(C,)``)."""

    kind: np.ndarray  # int64 (M,) T_PICKUP / T_DROPOFF
    passengers: np.ndarray  # int64 (M,) boarding (+) / alighting (-)
    pre: np.ndarray  # int64 (M,) the stop that must come before (a dropoff's pickup), -1 for none
    seq: np.ndarray  # int64 (M,) the vehicle's stop just before it in its plan, -1 for none
    lo: np.ndarray  # int64 (M,) the stop's points: point_*[lo:hi]
    hi: np.ndarray  # int64 (M,)
    slot: np.ndarray  # int64 (M,) its request's position in the trip, -1 for the vehicle's stops
    latest: np.ndarray  # float64 (M,) s, pickup: latest boarding; the vehicle's dropoff: latest arrival
    base: np.ndarray  # float64 (M,) s, a new dropoff: due by base + tt(pickup point, dropoff point)
    point_node: np.ndarray  # int64 (C,) node
    point_ready: np.ndarray  # float64 (C,) s, earliest departure (-inf: none)
    point_walk: np.ndarray  # float64 (C,) m, the rider's walk to or from it


class Route(NamedTuple):
    """A route through a :class:`StopTable`: per position (``(M,)``) the stop and its chosen point."""

    order: np.ndarray  # int64 (M,) stop index
    point: np.ndarray  # int64 (M,) index into the table's point_* arrays


class Workspace(NamedTuple):
    """Scratch of ``travel`` (one per thread, reused; :func:`~starsplus.dispatch.ilp.travel.workspace`).
    ``route`` holds the route the last call found, for :func:`~starsplus.dispatch.ilp.travel.write_route`."""

    table: StopTable
    route: Route  # the best route (the result)
    alt: Route  # the full search's, while it runs after the insertion heuristic's


class Candidates(NamedTuple):
    """Candidate vehicles per batch request, CSR: request ``i``'s are ``vehicle[ptr[i]:ptr[i + 1]]``."""

    ptr: np.ndarray  # int64 (n + 1,)
    vehicle: np.ndarray  # int32 (E,) vehicle index


class RvGraph(NamedTuple):
    """The RV graph per vehicle, CSR: vehicle ``vehicles[i]``'s edges are ``ptr[i]:ptr[i + 1]``, requests
    ascending."""

    vehicles: np.ndarray  # int64 (Vb,) the vehicles with an RV edge, ascending
    ptr: np.ndarray  # int64 (Vb + 1,)
    req: np.ndarray  # int64 (E,) batch-local request
    cost: np.ndarray  # float64 (E,) s, the time the request alone adds to the vehicle's plan


class TripSearch(NamedTuple):
    """How the RTV graph's trips are searched (and re-made when applied)."""

    insertion: int  # 0 exhaustive, 1 insertion (the vehicle's stops keep their order), >= 2: insertion
    #                 above that many stops
    max_set: int  # the largest meeting-point set (sizes the workspace)
    max_trip: int  # requests per trip, at most rtv.MAX_TRIP
    max_calls: int  # travel() calls per vehicle (the paper's time budget)
    chain: bool  # a trip's route by insertion along the trip, else the full search


class RtvTrips(NamedTuple):
    """The RTV graph: per vehicle of the :class:`RvGraph` (``Vb``) a slab of ``slab`` trips."""

    key: np.ndarray  # int64 (Vb, slab) packed trips (rtv.pack)
    cost: np.ndarray  # float64 (Vb, slab) s, the time the trip adds to the vehicle's plan
    n: np.ndarray  # int64 (Vb,) trips in the slab
    truncated: np.ndarray  # bool (Vb,) the search stopped at its budget of calls or at the slab's end


class TripRoutes(NamedTuple):
    """Per trip of one vehicle's slab (``(slab,)``) its route, for insertion along the trip."""

    n_stops: np.ndarray  # int64 (slab,) 0: not made yet, -1: infeasible
    s_node: np.ndarray  # int32 (slab, S)
    s_kind: np.ndarray  # int8 (slab, S)
    s_req: np.ndarray  # int32 (slab, S)
    s_pass: np.ndarray  # int32 (slab, S)
    s_earliest: np.ndarray  # float64 (slab, S) s
    s_latest: np.ndarray  # float64 (slab, S) s
    plan: np.ndarray  # float64 (slab,) s, the duration of the vehicle's plan before the trip
