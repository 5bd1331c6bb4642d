"""The parked vehicles, indexed by position: candidates that a request visits nearest first and stops at.

Most vehicles of a large fleet are *parked* at any time: active, with an empty stop list, standing
at their last stop. A parked vehicle ``v`` costs a request at least ``c1 (tt(loc, m_p) + tt(m_p,
m_d))`` (it drives to a pickup point, then to a dropoff point; holding costs ``c2 >= 0`` more), and
by the triangle inequality

    tt(loc, m_p) >= tt(loc, o) - max_{m in M_o} tt(m, o) >= |loc - o| / v_max - reach_o
    tt(m_p, m_d) >= min_{m_p in M_o} tt(m_p, d) - max_{m_d in M_d} tt(m_d, d) = ride_lb

(``v_max``: the largest great-circle speed of any edge; in RP ``reach_o = 0`` and ``ride_lb =
tt(o, d)``). So the grid cells of the parked vehicles are visited in order of their least distance
to ``o``, and the search stops at the first cell whose bound is above the best cost found: no
vehicle beyond it can win, however many there are. Within a cell, a vehicle whose bound (with
``tt(loc, o)``, which the candidate test reads anyway) is above the best is skipped unpriced. The
winner is the cheapest insertion, then the lowest vehicle id, whatever the order of the visit,
so this is exact: the same assignments as pricing every vehicle in range (the five check
scenarios' outputs are byte-identical, ``docs/benchmarks.md``).

The index is made at the start of every rebalancing interval from the vehicles as they are then
(:func:`fleet_index`): the parked ones in one grid, the others (*movers*: with stops, on a
rebalancing trip, or offline) in another, which the candidate search scans as before. A parked
vehicle that a request of the interval is assigned to becomes a mover: it is *joined* to a short
list that every later request of the interval scans with the movers, and left out of the parked
grid. A mover that empties its stop list during the interval stays a mover until the next index.

A request visits the parked vehicles through a cursor: :func:`open_visit`, then
:func:`next_parked` until it returns -1, each call given the cost to beat (the greedy: the best so
far; the batch dispatchers with ``dispatch.batch_candidates = "cheapest"``: the batch-size-th
cheapest so far). The bounds are the request's :class:`ParkedBound` (:func:`parked_bound`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from starsplus._compile.cache import njit_borrowing
from starsplus.dispatch.candidates import Grid, bucket, in_reach, spread
from starsplus.dispatch.insertion import BOUND_SLACK_S
from starsplus.model.fleet import advance
from starsplus.model.layouts import (
    I64,
    ST_BOUND,
    ST_COST_BOUND,
    ST_GRID,
    ST_RADIUS,
    ST_UPDATED,
)
from starsplus.oracle.query import tt

if TYPE_CHECKING:
    from starsplus.dispatch.state import SimState

__all__ = ["FleetIndex", "ParkedBound", "counted_in_reach", "fleet_index", "heap_pop", "heap_push", "join",
           "joined_in_reach", "next_parked", "open_visit", "parked_bound", "parked_cells"]


class FleetIndex(NamedTuple):
    """The vehicles by position for one rebalancing interval (module docstring)."""

    movers: Grid  # the vehicles that were not parked at the interval's start
    parked: Grid  # the parked ones (active, no stop), where they stand
    flag: np.ndarray  # int8 (V,): 1 while vehicle v is parked as ``parked`` says (0 once it is assigned)
    joined: np.ndarray  # int32 (V,): the vehicles that left ``parked`` in the interval, in order
    n_joined: np.ndarray  # int64 (1,): how many of ``joined`` are set
    cells: np.ndarray  # int64 (nx * ny,): scratch, a request's cells in order of distance
    dmin: np.ndarray  # float64 (nx * ny,): scratch, their least distance to the origin (m)
    heap_key: np.ndarray  # float64 (V,): scratch, a binary heap of parked vehicles by cost bound
    heap_item: np.ndarray  # int32 (V,): and the vehicles
    visit: np.ndarray  # int64 (4,): scratch, a request's visit: next cell, cells, heap size, vehicles in reach


class ParkedBound(NamedTuple):
    """A request's lower bound on the cost of a parked vehicle (:func:`parked_bound`)."""

    c1: float  # the cost of a second of driving
    ride: float  # s, a lower bound on the ride from any pickup point to any dropoff point
    vmax: float  # m/s, the largest great-circle speed of any edge
    d: int  # the destination node
    reach_d: float  # s, the longest drive from a point of M_d to d
    to_d: bool  # also bound the drive to the dropoff point (worth it when M_d is more than d)


def fleet_index(sim: SimState, prune: bool) -> FleetIndex:
    """The movers' and the parked vehicles' grids of the fleet as it is now (the interval's start).

    Without pruning (``dispatch.pruning = false``) every vehicle is a candidate of every request:
    no vehicle is parked then, and the movers' grid is the simulation's.
    """
    f = sim.fleet
    geom = sim.grid.geom
    n_cells = int(geom[3]) * int(geom[4])
    v = f.loc.shape[0]
    parked = (f.n_stops == 0) & (f.active == 1) if prune else np.zeros(v, dtype=bool)
    movers = sim.grid
    if prune:
        start, items = bucket(sim.node_x, sim.node_y, f.loc, np.flatnonzero(~parked).astype(np.int32), geom)
        movers = Grid(start, items, geom)
    start, items = bucket(sim.node_x, sim.node_y, f.loc, np.flatnonzero(parked).astype(np.int32), geom)
    standing = Grid(start, items, geom)
    return FleetIndex(movers, standing, parked.astype(np.int8), np.empty(v, np.int32), np.zeros(1, np.int64),
                      np.empty(n_cells, np.int64), np.empty(n_cells), np.empty(v), np.empty(v, np.int32),
                      np.zeros(4, np.int64))


@njit_borrowing(cache=True, inline="always")
def counted_in_reach(f, time_to, node_x, node_y, points, probe, v, stats):
    """:func:`in_reach`, counted in ``stats`` (listed, within the radius, within the bound): True for a candidate."""
    stats[ST_GRID] += 1
    res = in_reach(f, time_to, node_x, node_y, points, probe, v)
    if res == 0:
        return False
    stats[ST_RADIUS] += 1
    if res == 1:
        return False
    stats[ST_BOUND] += 1
    return True


@njit_borrowing(cache=True)
def joined_in_reach(f, rq, roads, points, probe, index, out, cnt, stats):
    """Append to ``out[cnt:]`` the vehicles joined to the movers this interval that pass the candidate
    test, brought up to ``probe.t_now``; returns the new count.

    Parameters
    ----------
    f : Fleet
    rq : RequestState
    roads : Roads
        The oracle and the nodes' coordinates.
    points : Points
        The meeting-point sets.
    probe : Probe
        The request.
    index : FleetIndex
        Its ``joined`` list is read.
    out : int32 array (V,)
        The candidates; ``out[:cnt]`` are the movers' already.
    cnt : int
        How many are set.
    stats : int64 array
        Counters (``ST_*``), added to.

    Returns
    -------
    int
        The number of candidates in ``out``.
    """
    time_to, next_hop_to, node_x, node_y = roads
    joined = index.joined
    t_now = probe.t_now
    for k in range(index.n_joined[0]):
        v = joined[k]
        if not counted_in_reach(f, time_to, node_x, node_y, points, probe, v, stats):
            continue
        if f.n_stops[v] > 0 and f.t_loc[v] <= t_now:
            advance(f, rq, time_to, next_hop_to, I64(v), t_now)
            stats[ST_UPDATED] += 1
        out[cnt] = v
        cnt += 1
    return cnt


@njit_borrowing(cache=True)
def parked_cells(index, probe):
    """The cells of the parked grid within ``probe.radius`` of the origin, nearest first.

    Writes them to ``index.cells`` and their least distance to the origin (m) to ``index.dmin``;
    returns how many. Without pruning there are no parked vehicles: 0.
    """
    geom = index.parked.geom
    cells, dmin = index.cells, index.dmin
    if not probe.prune:
        return 0
    x0, y0, cell = geom[0], geom[1], geom[2]
    nx, ny = int(geom[3]), int(geom[4])
    ox, oy, radius = probe.ox, probe.oy, probe.radius
    cx0 = max(int((ox - radius - x0) / cell), 0)
    cx1 = min(int((ox + radius - x0) / cell), nx - 1)
    cy0 = max(int((oy - radius - y0) / cell), 0)
    cy1 = min(int((oy + radius - y0) / cell), ny - 1)
    start = index.parked.start
    n = 0
    for cy in range(cy0, cy1 + 1):
        ylo = y0 + cy * cell
        dy = max(ylo - oy, oy - (ylo + cell), 0.0)
        for cx in range(cx0, cx1 + 1):
            c = cy * nx + cx
            if start[c + 1] == start[c]:
                continue  # no parked vehicle there
            xlo = x0 + cx * cell
            dx = max(xlo - ox, ox - (xlo + cell), 0.0)
            # insertion sort by distance: a few dozen cells
            d = np.sqrt(dx * dx + dy * dy)
            k = n
            while k > 0 and dmin[k - 1] > d:
                dmin[k] = dmin[k - 1]
                cells[k] = cells[k - 1]
                k -= 1
            dmin[k] = d
            cells[k] = c
            n += 1
    return n


@njit_borrowing(cache=True)
def join(index, v):
    """Vehicle ``v`` was assigned a request: a parked one joins the movers for the rest of the interval."""
    if index.flag[v] == 1:
        index.flag[v] = 0
        index.joined[index.n_joined[0]] = v
        index.n_joined[0] += 1


@njit_borrowing(cache=True, inline="always")
def heap_push(keys, items, n, key, item):
    """Push ``(key, item)`` onto the binary min-heap ``keys[:n]``, ``items[:n]``; returns the new size."""
    k = n
    while k > 0:
        up = (k - 1) >> 1
        if keys[up] <= key:
            break
        keys[k] = keys[up]
        items[k] = items[up]
        k = up
    keys[k] = key
    items[k] = item
    return n + 1


@njit_borrowing(cache=True, inline="always")
def heap_pop(keys, items, n):
    """Pop the least key of the binary min-heap ``keys[:n]``; returns it, its item and the new size."""
    key, item = keys[0], items[0]
    n -= 1
    last_k, last_i = keys[n], items[n]
    k = 0
    while True:
        child = 2 * k + 1
        if child >= n:
            break
        if child + 1 < n and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= last_k:
            break
        keys[k] = keys[child]
        items[k] = items[child]
        k = child
    if n > 0:
        keys[k] = last_k
        items[k] = last_i
    return key, item, n


@njit_borrowing(cache=True, inline="always")
def parked_bound(node_x, node_y, time_to, points, probe, d, c1, vmax, to_d):
    """The :class:`ParkedBound` of the request of ``probe`` to ``d`` (module docstring).

    The ride's bound is the larger of ``min_{m_p in M_o} tt(m_p, d) - max_{m_d in M_d} tt(m_d, d)``
    (the triangle inequality; ``tt(o, d)`` in RP) and the great-circle distance between the two sets
    over ``vmax``, less :data:`~starsplus.dispatch.insertion.BOUND_SLACK_S`.
    """
    mp_indptr, mp_nodes = points.indptr, points.nodes
    spread_d, reach_d = 0.0, 0.0
    for kd in range(mp_indptr[d], mp_indptr[d + 1]):
        m = mp_nodes[kd]
        g = spread(node_x, node_y, m, node_x[d], node_y[d])
        if g > spread_d:
            spread_d = g
        x = tt(time_to, m, d)
        if x > reach_d:
            reach_d = x
    ride_lb = np.inf
    for kp in range(mp_indptr[probe.o], mp_indptr[probe.o + 1]):
        x = tt(time_to, mp_nodes[kp], d)
        if x < ride_lb:
            ride_lb = x
    ride_lb -= reach_d
    great_circle = (spread(node_x, node_y, d, probe.ox, probe.oy) - probe.spread_o - spread_d) / vmax
    return ParkedBound(c1, max(ride_lb, great_circle) - BOUND_SLACK_S, vmax, d, reach_d, to_d)


@njit_borrowing(cache=True, inline="always")
def open_visit(index, probe):
    """Start the request's visit of the parked vehicles (:func:`next_parked`): its cells, nearest first."""
    visit = index.visit
    visit[0], visit[1], visit[2], visit[3] = 0, parked_cells(index, probe), 0, 0


@njit_borrowing(cache=True, inline="always")
def next_parked(f, roads, points, probe, index, bound, beat, stats):
    """The next parked vehicle for the request to price, least bound first; -1 once none left can cost
    ``beat`` or less.

    Parameters
    ----------
    f : Fleet
    roads : Roads
        The oracle and the nodes' coordinates.
    points : Points
        The meeting-point sets.
    probe : Probe
        The request.
    index : FleetIndex
        The parked vehicles; ``index.visit`` holds the visit (:func:`open_visit`), and its last
        field counts the vehicles that passed the candidate test.
    bound : ParkedBound
        The request's bounds.
    beat : float
        The cost to beat: a vehicle whose bound is above it is not returned (nor any after it).
    stats : int64 array
        Counters (``ST_*``), added to (``ST_COST_BOUND``: the vehicles left out by the bound).

    Returns
    -------
    int
        A vehicle, or -1.
    """
    time_to, node_x, node_y = roads.time_to, roads.node_x, roads.node_y
    visit, heap_key, heap_item, dmin, cells = index.visit, index.heap_key, index.heap_item, index.dmin, index.cells
    p_start, p_items, flag, loc = index.parked.start, index.parked.items, index.flag, f.loc
    c1, ride, vmax = bound.c1, bound.ride, bound.vmax
    o, ox, oy, reach_o, spread_o = probe.o, probe.ox, probe.oy, probe.reach_o, probe.spread_o
    n_cells = visit[1]
    while True:
        q, n_heap = visit[0], visit[2]
        cell_lb = c1 * (max(dmin[q] - spread_o, 0.0) / vmax + ride) if q < n_cells else np.inf
        if n_heap > 0 and heap_key[0] <= cell_lb:
            key, v, n_heap = heap_pop(heap_key, heap_item, n_heap)
            visit[2] = n_heap
            if key > beat:
                stats[ST_COST_BOUND] += n_heap + 1  # they, and every vehicle not in the heap yet, cannot win
                visit[0], visit[2] = n_cells, 0
                return -1
            return v
        if q == n_cells or cell_lb > beat:
            stats[ST_COST_BOUND] += n_heap
            visit[0], visit[2] = n_cells, 0
            return -1  # every vehicle left is in a cell as far or farther
        c = cells[q]
        visit[0] = q + 1
        for k in range(p_start[c], p_start[c + 1]):
            v = p_items[k]
            if flag[v] == 0:
                continue  # assigned in this interval: priced with the movers
            if not counted_in_reach(f, time_to, node_x, node_y, points, probe, v, stats):
                continue
            visit[3] += 1
            lv = loc[v]
            to_p = max(tt(time_to, lv, o) - reach_o, (spread(node_x, node_y, lv, ox, oy) - spread_o) / vmax)
            key = c1 * (to_p + ride)
            if bound.to_d:  # and the bound on the drive to the dropoff point
                key = max(key, c1 * (tt(time_to, lv, bound.d) - bound.reach_d - BOUND_SLACK_S))
            n_heap = heap_push(heap_key, heap_item, n_heap, key, v)
        visit[2] = n_heap
