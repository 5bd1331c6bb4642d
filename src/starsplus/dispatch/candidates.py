"""Candidate vehicles for a request: a uniform grid over vehicle positions and the paper's pruning.

The grid is rebuilt every rebalancing interval at ``t_grid`` from the node each vehicle is
committed to then. A vehicle that was at ``loc`` at ``t_grid`` cannot reach the pickup before
``t_grid + |loc - o| / v_max`` (``v_max`` is the largest great-circle speed of any edge), so only
vehicles within the great-circle radius ``(latest_pickup - t_grid) * v_max`` (+ ``D_w`` when riders
walk) are looked at: the paper's great-circle bound, exact and safe even though vehicles move
between rebuilds. Survivors are then checked with the oracle's lower bound
``t_loc + tt(loc, o) <= latest_pickup`` *before* their state is brought up to date, so only the
vehicles that can really make it are updated and evaluated.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from starsplus._compile.cache import njit, njit_borrowing
from starsplus.dispatch.insertion import BOUND_SLACK_S
from starsplus.model.fleet import K_ROAM, advance
from starsplus.model.layouts import I64, ST_BOUND, ST_GRID, ST_RADIUS, ST_UPDATED
from starsplus.oracle.query import tt


class Grid(NamedTuple):
    """Vehicles bucketed by grid cell (built by :func:`build_grid` from :func:`grid_geometry`).

    ``start`` (int64, ``nx * ny + 1``) is a CSR index over the cells into ``items`` (int32, the
    vehicles sorted by cell); ``geom`` (float64, 5) is ``x0, y0, cell_m, nx, ny`` (metres, counts).
    """

    start: np.ndarray  # int64 (nx*ny + 1,) CSR over cells
    items: np.ndarray  # int32 (V,) vehicles sorted by cell
    geom: np.ndarray  # float64 (5,): x0, y0, cell_m, nx, ny


class Roads(NamedTuple):
    """What the candidate search reads of the network: the oracle and the nodes' coordinates."""

    time_to: object  # the travel times: the matrix or the cover cache's arrays (starsplus.oracle.query.tt)
    next_hop_to: object  # the next hops, from the same oracle (starsplus.oracle.query.next_hop)
    node_x: np.ndarray  # float64 (n,) metres
    node_y: np.ndarray  # float64 (n,) metres


class Reach(NamedTuple):
    """How far the candidate search looks (the same for every request of an interval)."""

    prune: bool  # the grid and the great-circle radius (dispatch.pruning); else every vehicle
    t_grid: float  # s, when the grid was built (vehicles were at their cell then)
    vmax: float  # m/s, the largest great-circle speed of any edge
    walk_m: float  # D_w, which widens the radius for meeting points


class Probe(NamedTuple):
    """One request's side of the candidate test, computed once per request (:func:`probe_of`)."""

    o: int  # the origin node
    t_now: float  # s, the decision time
    latest_p: float  # s, latest boarding
    ox: float  # m, the origin's projected coordinates
    oy: float
    radius: float  # m, the great-circle radius (``(latest_p - t_grid) v_max + D_w``)
    prune: bool  # the radius applies (dispatch.pruning)
    reach_o: float  # s, the longest drive from a point of M_o to o
    spread_o: float  # m, the farthest point of M_o from o (great circle, projected)


def grid_geometry(node_x: np.ndarray, node_y: np.ndarray, cell_m: float) -> np.ndarray:
    """Cell layout covering the network's bounding box (metres)."""
    x0, y0 = float(node_x.min()), float(node_y.min())
    nx = int((node_x.max() - x0) // cell_m) + 1
    ny = int((node_y.max() - y0) // cell_m) + 1
    return np.array([x0, y0, cell_m, nx, ny], dtype=np.float64)


@njit(cache=True)
def build_grid(node_x, node_y, loc, geom):
    """Bucket vehicles by the cell of their ``loc`` (counting sort, O(V))."""
    return bucket(node_x, node_y, loc, np.arange(loc.shape[0], dtype=np.int32), geom)


@njit(cache=True)
def bucket(node_x, node_y, loc, ids, geom):
    """Bucket the vehicles ``ids`` (ascending) by the cell of their ``loc`` (counting sort).

    Parameters
    ----------
    node_x, node_y : float64 arrays (n,)
        The nodes' projected coordinates, metres.
    loc : int32 array (V,)
        Every vehicle's node.
    ids : int32 array
        The vehicles to bucket, ascending (they stay ascending within a cell).
    geom : float64 array (5,)
        The cell layout (:func:`grid_geometry`).

    Returns
    -------
    start : int64 array (nx * ny + 1,)
        CSR index over the cells into ``items``.
    items : int32 array (len(ids),)
        The vehicles sorted by cell.
    """
    x0, y0, cell = geom[0], geom[1], geom[2]
    nx, ny = int(geom[3]), int(geom[4])
    n = ids.shape[0]
    cell_of = np.empty(n, dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for k in range(n):
        lv = loc[ids[k]]
        cx = int((node_x[lv] - x0) / cell)
        cy = int((node_y[lv] - y0) / cell)
        c = min(max(cy, 0), ny - 1) * nx + min(max(cx, 0), nx - 1)
        cell_of[k] = c
        start[c + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, dtype=np.int32)
    for k in range(n):
        c = cell_of[k]
        items[fill[c]] = ids[k]
        fill[c] += 1
    return start, items


@njit_borrowing(cache=True, inline="always")
def probe_of(node_x, node_y, time_to, points, o, t_now, latest_p, t_grid, vmax, walk_m, prune):
    """The :class:`Probe` of a request from ``o`` decided at ``t_now`` (s), boarding by ``latest_p`` (s)."""
    mp_indptr, mp_nodes = points.indptr, points.nodes
    reach_o = 0.0
    spread_o = 0.0
    ox, oy = node_x[o], node_y[o]
    for k in range(mp_indptr[o], mp_indptr[o + 1]):
        m = mp_nodes[k]
        x = tt(time_to, m, o)
        if x > reach_o:
            reach_o = x
        g = spread(node_x, node_y, m, ox, oy)
        if g > spread_o:
            spread_o = g
    radius = max(latest_p - t_grid, 0.0) * vmax + walk_m
    return Probe(o, t_now, latest_p, ox, oy, radius, prune, reach_o, spread_o)


@njit_borrowing(cache=True, inline="always")
def spread(node_x, node_y, m, x, y):
    """The great-circle (projected) distance from node ``m`` to the point ``(x, y)``, metres."""
    dx = node_x[m] - x
    dy = node_y[m] - y
    return np.sqrt(dx * dx + dy * dy)


@njit_borrowing(cache=True, inline="always")
def in_reach(f, time_to, node_x, node_y, points, probe, v):
    """The candidate test of :func:`vehicles_in_reach` for vehicle ``v``: 0 (offline, or outside the
    great-circle radius), 1 (the oracle's bound: no point of ``M_o`` reachable by ``probe.latest_p``)
    or 2 (a candidate).

    ``probe.reach_o`` (s): the longest drive from a point of ``M_o`` to ``o``; by the triangle
    inequality no point of ``M_o`` is nearer to the vehicle than ``tt(loc, o) - reach_o``, so one
    lookup prunes most of the vehicles the loop over ``M_o`` would (and only those).
    """
    o, t_now, latest_p, ox, oy, radius, prune, reach_o, _ = probe
    if f.active[v] == 0:
        return 0
    lv = f.loc[v]
    if prune:
        dx = node_x[lv] - ox
        dy = node_y[lv] - oy
        if dx * dx + dy * dy > radius * radius:
            return 0
    idle = f.n_stops[v] == 0 or f.s_kind[v, 0] == K_ROAM
    t_start = max(f.t_loc[v], t_now) if idle else f.t_loc[v]
    if t_start + tt(time_to, lv, o) - reach_o > latest_p + BOUND_SLACK_S:
        return 1
    for k in range(points.indptr[o], points.indptr[o + 1]):
        if t_start + tt(time_to, lv, points.nodes[k]) <= latest_p:
            return 2
    return 1  # lower bound: even driving straight to any pickup point is too late


@njit_borrowing(cache=True)
def vehicles_in_reach(f, rq, roads, grid, points, reach, o, t_now, latest_p, out, stats):
    """Vehicles that may reach a pickup point of ``o`` by ``latest_p``, brought up to ``t_now``.

    The grid and the great-circle radius first (``reach``), then the oracle's bound on the
    nearest point of ``M_o``; the survivors are brought up to ``t_now`` (:func:`advance`).

    Parameters
    ----------
    f : Fleet
    rq : RequestState
    roads : Roads
        The oracle and the nodes' coordinates.
    grid : Grid
        The vehicles by grid cell, as they were at ``reach.t_grid``.
    points : Points
        The meeting-point sets (``points.dist`` is not read).
    reach : Reach
        Pruning on or off, the grid's time, ``v_max`` and ``D_w`` (which widens the radius: the
        rider walks towards the vehicle).
    o : int
        The request's origin node.
    t_now : float, s
        Decision time.
    latest_p : float, s
        Latest boarding time.
    out : int array (V,)
        Receives the candidates.
    stats : int64 array
        Counters (``ST_*``), added to.

    Returns
    -------
    int
        The number of candidates written to ``out``.
    """
    time_to, next_hop_to, node_x, node_y = roads
    g_start, g_items, geom = grid
    prune, t_grid, vmax, walk_m = reach
    probe = probe_of(node_x, node_y, time_to, points, o, t_now, latest_p, t_grid, vmax, walk_m, prune)
    ox, oy, radius = probe.ox, probe.oy, probe.radius
    n_stops, t_loc = f.n_stops, f.t_loc
    cnt = 0
    if prune:
        x0, y0, cell = geom[0], geom[1], geom[2]
        nx, ny = int(geom[3]), int(geom[4])
        cx0 = max(int((ox - radius - x0) / cell), 0)
        cx1 = min(int((ox + radius - x0) / cell), nx - 1)
        cy0 = max(int((oy - radius - y0) / cell), 0)
        cy1 = min(int((oy + radius - y0) / cell), ny - 1)
        for cy in range(cy0, cy1 + 1):
            for k in range(g_start[cy * nx + cx0], g_start[cy * nx + cx1 + 1]):
                out[cnt] = g_items[k]
                cnt += 1
    else:
        for v in range(f.loc.shape[0]):
            out[v] = v
        cnt = f.loc.shape[0]
    stats[ST_GRID] += cnt
    kept = 0
    n_radius = 0
    for k in range(cnt):
        v = out[k]
        res = in_reach(f, time_to, node_x, node_y, points, probe, v)
        if res == 0:
            continue
        n_radius += 1
        if res == 1:
            continue
        out[kept] = v
        kept += 1
    stats[ST_RADIUS] += n_radius
    stats[ST_BOUND] += kept
    for k in range(kept):
        v = out[k]
        if n_stops[v] > 0 and t_loc[v] <= t_now:
            advance(f, rq, time_to, next_hop_to, I64(v), t_now)  # only when something happened since
            stats[ST_UPDATED] += 1
    return kept
