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
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from starsplus._compile.cache import njit_borrowing
from starsplus.dispatch.candidates import Grid, bucket, in_reach
from starsplus.model.fleet import advance
from starsplus.model.layouts import I64, ST_BOUND, ST_GRID, ST_RADIUS, ST_UPDATED

if TYPE_CHECKING:
    from starsplus.dispatch.state import SimState

__all__ = ["FleetIndex", "counted_in_reach", "fleet_index", "heap_pop", "heap_push", "join", "joined_in_reach",
           "parked_cells"]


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
                      np.empty(n_cells, np.int64), np.empty(n_cells), np.empty(v), np.empty(v, np.int32))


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
